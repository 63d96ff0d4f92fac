//! Throughput benchmark of [`BatchSim`] under contact-rich motion (`mpcrl bench sim`).
//!
//! Targets are `q0 + amplitude · sin(2π f t + φ_env + joint index)` with a per-env phase, set at
//! every control step; robots stumble and fall, which is realistic RL load (compute.md §2).
//! `scripts/bench/mujoco_sim.py` steps the same MJCF the same way in MuJoCo.

use std::sync::Arc;
use std::time::Instant;

use crate::batch::BatchSim;
use crate::config::SimConfig;
use crate::error::SimError;
use crate::model::RobotModel;

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchOptions {
    /// Env counts to run.
    pub envs: Vec<usize>,
    /// rayon thread counts to run each env count with.
    pub threads: Vec<usize>,
    /// Control steps per env per measurement.
    pub control_steps: usize,
    /// Target amplitude, rad.
    pub amplitude_rad: f32,
    /// Target frequency, Hz.
    pub frequency_hz: f32,
    /// Batch seed.
    pub seed: u64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            envs: vec![1, 64, 512],
            threads: vec![2],
            control_steps: 100,
            amplitude_rad: 0.2,
            frequency_hz: 1.5,
            seed: 0,
        }
    }
}

/// One measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchRow {
    /// Number of envs.
    pub envs: usize,
    /// rayon threads.
    pub threads: usize,
    /// Env steps (control rate) per wall-clock second.
    pub env_steps_per_sec: f64,
    /// Process CPU time per env step (control rate), µs (`None` without `/proc`).
    pub cpu_us_per_env_step: Option<f64>,
    /// Wall time per env step, µs.
    pub wall_us_per_env_step: f64,
    /// Physics steps per control step.
    pub decimation: u32,
    /// Largest |joint velocity| over all envs after the last step, rad/s: a sanity check that
    /// the timed run did not blow up (a stable run stays at a few rad/s).
    pub max_joint_speed_radps: f32,
}

/// Process CPU time (user + system, all threads), seconds, from `/proc/self/stat`.
pub fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the ")" that closes the command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// Runs the benchmark for every (envs, threads) pair.
pub fn run_bench(
    model: Arc<RobotModel>,
    config: &SimConfig,
    opts: &BenchOptions,
) -> Result<Vec<BenchRow>, SimError> {
    let mut rows = Vec::new();
    for &threads in &opts.threads {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| SimError::ThreadPool {
                threads,
                message: e.to_string(),
            })?;
        for &n in &opts.envs {
            let row = pool.install(|| bench_one(model.clone(), config, opts, n, threads))?;
            rows.push(row);
        }
    }
    Ok(rows)
}

fn bench_one(
    model: Arc<RobotModel>,
    config: &SimConfig,
    opts: &BenchOptions,
    n: usize,
    threads: usize,
) -> Result<BenchRow, SimError> {
    let mut sim = BatchSim::new(model.clone(), config.clone(), n, opts.seed)?;
    let nj = model.joints.len();
    let q0 = model.default_joint_pos_rad();
    let dt = sim.control_dt_secs();
    let mut targets = vec![0.0f32; n * nj];
    let omega = std::f32::consts::TAU * opts.frequency_hz;
    let fill = |k: usize, targets: &mut [f32]| {
        let t = k as f32 * dt;
        for e in 0..n {
            let phase = e as f32 * 0.7;
            for (j, q) in q0.iter().enumerate() {
                if let Some(slot) = targets.get_mut(e * nj + j) {
                    *slot = q + opts.amplitude_rad * (omega * t + phase + j as f32).sin();
                }
            }
        }
    };
    // Warm-up: a few steps outside the timing.
    for k in 0..5 {
        fill(k, &mut targets);
        sim.step(&targets)?;
    }
    let cpu0 = process_cpu_secs();
    let t0 = Instant::now();
    for k in 0..opts.control_steps {
        fill(k + 5, &mut targets);
        sim.step(&targets)?;
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (cpu0, process_cpu_secs()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let total = (n * opts.control_steps) as f64;
    let mut max_joint_speed_radps = 0.0f32;
    for e in 0..n {
        if let Some(s) = sim.sensors(e) {
            for v in &s.joint_vel_radps {
                max_joint_speed_radps = max_joint_speed_radps.max(v.abs());
            }
        }
    }
    Ok(BenchRow {
        envs: n,
        threads,
        env_steps_per_sec: total / wall,
        cpu_us_per_env_step: cpu.map(|c| c / total * 1e6),
        wall_us_per_env_step: wall / total * 1e6,
        decimation: config.decimation,
        max_joint_speed_radps,
    })
}
