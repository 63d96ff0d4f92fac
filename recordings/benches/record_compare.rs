//! Benchmark (no criterion): recording cost per env-step and bytes per env per control step for
//! 256 humanoid envs (30 bodies each) at 50 Hz, and compare throughput.
//!
//! `cargo bench -p mpcrl-recordings --bench record_compare [-- STEPS]`

use std::time::Instant;

use mpcrl_recordings::synthetic::{SyntheticSpec, body_poses, step_time_ns};
use mpcrl_recordings::{
    IterationMetrics, PlanBatch, Recorder, RecorderOptions, RunHeader, SolveStatus, Tolerances,
    compare,
};

const ENVS: u32 = 256;
const BODIES: u32 = 30;
const TERMS: usize = 16;
const LANDMARKS: usize = 5;
const HORIZON: usize = 10;
const NX: usize = 9;
const NU: usize = 12;
const MPC_EVERY: u64 = 5;
const STEPS_PER_ITERATION: u64 = 24;
/// Humanoid env step with rapier impulse 4:4:w on 2 cores (4,190 env steps/s):
/// shared/spec/compute.md, "env steps/s at 50 Hz" table.
const BASELINE_ENV_STEP_US: f64 = 1e6 / 4190.0;

struct StepData {
    pos: Vec<f32>,
    quat: Vec<f32>,
    raw: Vec<f32>,
    landmarks: Vec<f32>,
}

fn wave(i: usize, step: u64, salt: usize) -> f32 {
    let ph = ((i * 2_654_435_761 + salt * 40_503) % 6283) as f32 * 1e-3;
    (0.02 * step as f32 * std::f32::consts::TAU + ph).sin()
}

fn run(
    path: &std::path::Path,
    steps: u64,
    data: &[StepData],
    options: RecorderOptions,
) -> (f64, u64) {
    let envs = ENVS as usize;
    let header = RunHeader {
        task: "humanoid-bench".into(),
        config_toml: "[bench]\nnum_envs = 256\n".into(),
        seeds: vec![1],
        num_envs: ENVS,
        dt_secs: 0.02,
        body_names: (0..BODIES).map(|b| format!("link{b}")).collect(),
        term_names: (0..TERMS).map(|t| format!("term{t}")).collect(),
        term_weights: vec![1.0; TERMS],
        ..Default::default()
    };
    let all_envs: Vec<u32> = (0..ENVS).collect();
    let states: Vec<f32> = (0..envs * (HORIZON + 1) * NX)
        .map(|i| wave(i, 0, 3))
        .collect();
    let inputs: Vec<f32> = (0..envs * HORIZON * NU)
        .map(|i| 300.0 * wave(i, 0, 4))
        .collect();
    let lm: Vec<f32> = (0..envs * LANDMARKS * NX).map(|i| wave(i, 0, 5)).collect();
    let status = vec![SolveStatus::Solved; envs];
    let iterations: Vec<u32> = (0..ENVS).map(|e| 10 + e % 7).collect();
    let res: Vec<f32> = (0..envs).map(|e| 1e-4 * e as f32).collect();
    let weights = vec![1.0f32; TERMS];
    let t0 = Instant::now();
    let mut rec = Recorder::create_with_options(path, header, options).expect("create");
    for step in 0..steps {
        let d = &data[step as usize % data.len()];
        let t = step_time_ns(step, 0.02);
        rec.log_bodies(t, &d.pos, &d.quat).expect("bodies");
        rec.log_reward_terms(t, &d.raw, &weights).expect("terms");
        rec.log_landmark_rewards(t, LANDMARKS as u32, &d.landmarks)
            .expect("landmarks");
        if step % MPC_EVERY == 0 {
            let batch = PlanBatch {
                horizon: HORIZON as u32,
                state_dim: NX as u32,
                input_dim: NU as u32,
                num_landmarks: LANDMARKS as u32,
                env_ids: &all_envs,
                predicted_states: &states,
                predicted_inputs: &inputs,
                landmarks: &lm,
                status: &status,
                iterations: &iterations,
                primal_residual: &res,
                dual_residual: &res,
            };
            rec.log_mpc_plans(t, &batch).expect("plans");
        }
        if (step + 1) % STEPS_PER_ITERATION == 0 {
            rec.log_iteration(
                t,
                &IterationMetrics {
                    iteration: step / STEPS_PER_ITERATION,
                    ..Default::default()
                },
            )
            .expect("iteration");
            rec.flush().expect("flush");
        }
    }
    let summary = rec.finish().expect("finish");
    (t0.elapsed().as_secs_f64(), summary.file_bytes)
}

fn main() {
    let steps: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(250);
    let dir = std::env::temp_dir().join(format!("mpcrl-rec-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let spec = SyntheticSpec {
        num_envs: ENVS,
        bodies_per_env: BODIES,
        ..SyntheticSpec::default()
    };
    let envs = ENVS as usize;
    let data: Vec<StepData> = (0..steps)
        .map(|step| {
            let (pos, _) = body_poses(&spec, step);
            // Full quaternions (all four components moving), as a real humanoid's links have.
            let quat: Vec<f32> = (0..envs * BODIES as usize)
                .flat_map(|row| {
                    let q = [
                        wave(row, step, 6),
                        wave(row, step, 7),
                        wave(row, step, 8),
                        2.0 + wave(row, step, 9),
                    ];
                    let n = q.iter().map(|x| x * x).sum::<f32>().sqrt();
                    q.map(|x| x / n)
                })
                .collect();
            StepData {
                pos,
                quat,
                raw: (0..envs * TERMS).map(|i| wave(i, step, 1)).collect(),
                landmarks: (0..envs * LANDMARKS)
                    .map(|i| (-wave(i, step, 2).abs()).exp())
                    .collect(),
            }
        })
        .collect();
    let env_steps = (steps * ENVS as u64) as f64;
    println!(
        "256 envs x 30 bodies, {steps} control steps at 50 Hz; MPC N=10 every 5 steps; {TERMS} reward terms"
    );
    let configs: Vec<(&str, RecorderOptions)> = vec![
        ("default (zstd 3, 1 MiB chunks)", RecorderOptions::default()),
        (
            "zstd 1",
            RecorderOptions {
                zstd_level: 1,
                ..RecorderOptions::default()
            },
        ),
        (
            "zstd 9",
            RecorderOptions {
                zstd_level: 9,
                ..RecorderOptions::default()
            },
        ),
        (
            "256 KiB chunks",
            RecorderOptions {
                chunk_size_bytes: 256 << 10,
                ..RecorderOptions::default()
            },
        ),
        (
            "+ /tf for all 256 envs",
            RecorderOptions {
                tf_envs: (0..ENVS).collect(),
                ..RecorderOptions::default()
            },
        ),
    ];
    let mut default_file = None;
    for (name, options) in configs {
        let path = dir.join(format!("bench-{}.mcap", name.len()));
        let (secs, bytes) = run(&path, steps, &data, options);
        let us_per_env_step = secs * 1e6 / env_steps;
        println!(
            "write [{name}]: {:.3} s, {:.3} us per env-step ({:.2} % of the {:.0} us humanoid env step), {:.0} B per env per control step, {:.1} MB",
            secs,
            us_per_env_step,
            100.0 * us_per_env_step / BASELINE_ENV_STEP_US,
            BASELINE_ENV_STEP_US,
            bytes as f64 / env_steps,
            bytes as f64 / 1e6
        );
        if default_file.is_none() {
            default_file = Some((path, bytes));
        } else {
            let _ = std::fs::remove_file(&path);
        }
    }
    let Some((path, bytes)) = default_file else {
        return;
    };
    let copy = dir.join("copy.mcap");
    std::fs::copy(&path, &copy).expect("copy");
    for _ in 0..2 {
        let t0 = Instant::now();
        let report = compare(&path, &copy, &Tolerances::exact()).expect("compare");
        let secs = t0.elapsed().as_secs_f64();
        assert!(report.within_tolerance());
        println!(
            "compare: {:.3} s for 2 x {:.1} MB files: {:.0} MB/s of file, {:.0} MB/s of decoded payload",
            secs,
            bytes as f64 / 1e6,
            2.0 * bytes as f64 / 1e6 / secs,
            report.payload_bytes as f64 / 1e6 / secs
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
