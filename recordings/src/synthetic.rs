//! A small deterministic synthetic recording with every message type, for tests, benchmarks and
//! the golden test until real runs exist.
//!
//! Values are smooth functions of (seed, env, body, step) — sinusoids with seeded phases — so the
//! same [`SyntheticSpec`] always gives the same messages, and a [`Perturbation`] changes exactly
//! one known field of one env from one known step on.

use std::path::Path;
use std::time::Duration;

use crate::error::RecordingError;
use crate::schema::{Event, IterationMetrics, Scalar, SolveStatus};
use crate::writer::{
    PlanBatch, Recorder, RecorderOptions, RecordingSummary, Rgba, RunHeader, SceneEntityInput,
    ScenePrimitive,
};

/// A change injected into one env's body positions from one step on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// First control step changed.
    pub step: u64,
    /// Env changed.
    pub env: u32,
    /// Body whose x position is offset.
    pub body: u32,
    /// Offset in metres added to that x position from `step` on.
    pub delta_m: f32,
}

/// What [`write_synthetic`] writes.
#[derive(Clone, Debug, PartialEq)]
pub struct SyntheticSpec {
    /// Seed of the phases.
    pub seed: u64,
    /// Envs.
    pub num_envs: u32,
    /// Bodies per env.
    pub bodies_per_env: u32,
    /// Control steps.
    pub steps: u64,
    /// Control step (s).
    pub dt_secs: f64,
    /// MPC horizon N.
    pub horizon: u32,
    /// MPC state dimension.
    pub state_dim: u32,
    /// MPC input dimension.
    pub input_dim: u32,
    /// Landmarks per plan.
    pub num_landmarks: u32,
    /// MPC solved every this many steps (all envs at once).
    pub mpc_every_steps: u64,
    /// Reward terms.
    pub num_terms: u32,
    /// Steps per training iteration (metrics and a flush at each boundary).
    pub steps_per_iteration: u64,
    /// Write a tiny PNG frame every this many steps (0 = none).
    pub frame_every_steps: u64,
    /// Write a Foxglove scene (contact arrows, CoM line, cubes, spheres, cylinders) for env 0 every
    /// this many steps (0 = none).
    pub scene_every_steps: u64,
    /// Optional injected change.
    pub perturbation: Option<Perturbation>,
    /// Recorder options.
    pub options: RecorderOptions,
}

impl Default for SyntheticSpec {
    /// 4 envs × 5 bodies, 120 steps at 50 Hz, N = 10 plans every 5 steps, every channel.
    fn default() -> Self {
        Self {
            seed: 7,
            num_envs: 4,
            bodies_per_env: 5,
            steps: 120,
            dt_secs: 0.02,
            horizon: 10,
            state_dim: 9,
            input_dim: 12,
            num_landmarks: 5,
            mpc_every_steps: 5,
            num_terms: 6,
            steps_per_iteration: 24,
            frame_every_steps: 40,
            scene_every_steps: 10,
            perturbation: None,
            options: RecorderOptions {
                tf_envs: vec![0],
                ..RecorderOptions::deterministic()
            },
        }
    }
}

/// splitmix64: a tiny, well-mixed, seedable generator.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Uniform phase in [0, 2π) for a key.
fn phase(seed: u64, a: u64, b: u64, c: u64) -> f32 {
    let h = mix(seed ^ mix(a ^ mix(b ^ mix(c))));
    (h >> 40) as f32 / (1u64 << 24) as f32 * std::f32::consts::TAU
}

/// Sim time of a step in integer ns (exact: dt is rounded to ns once).
pub fn step_time_ns(step: u64, dt_secs: f64) -> u64 {
    let dt_ns = (dt_secs * 1e9).round() as u64;
    step * dt_ns
}

/// Body names used by the synthetic recording.
pub fn body_names(bodies: u32) -> Vec<String> {
    (0..bodies)
        .map(|b| {
            if b == 0 {
                "pelvis".to_string()
            } else {
                format!("link{b}")
            }
        })
        .collect()
}

/// Reward term names used by the synthetic recording.
pub fn term_names(terms: u32) -> Vec<String> {
    const NAMES: [&str; 6] = [
        "track_lin_vel",
        "track_ang_vel",
        "mpc_com",
        "mpc_com_vel",
        "action_rate",
        "alive",
    ];
    (0..terms as usize)
        .map(|i| {
            NAMES
                .get(i)
                .map_or_else(|| format!("term{i}"), |n| (*n).to_string())
        })
        .collect()
}

/// The header [`write_synthetic`] writes for `spec`.
pub fn synthetic_header(spec: &SyntheticSpec) -> RunHeader {
    let config_toml = format!(
        "[synthetic]\nseed = {}\nnum_envs = {}\nbodies_per_env = {}\nsteps = {}\ndt_secs = {}\n",
        spec.seed, spec.num_envs, spec.bodies_per_env, spec.steps, spec.dt_secs
    );
    RunHeader {
        task: "synthetic".into(),
        config_toml,
        seeds: vec![spec.seed],
        num_envs: spec.num_envs,
        dt_secs: spec.dt_secs,
        git_rev: String::new(),
        body_names: body_names(spec.bodies_per_env),
        term_names: term_names(spec.num_terms),
        term_weights: (0..spec.num_terms)
            .map(|i| 1.0 / (1.0 + i as f32))
            .collect(),
        extra: Default::default(),
    }
}

/// Body poses of all envs at `step`: (`position_m`, `orientation_xyzw`).
pub fn body_poses(spec: &SyntheticSpec, step: u64) -> (Vec<f32>, Vec<f32>) {
    let (envs, bodies) = (spec.num_envs as usize, spec.bodies_per_env as usize);
    let t = (step as f64 * spec.dt_secs) as f32;
    let mut pos = Vec::with_capacity(envs * bodies * 3);
    let mut quat = Vec::with_capacity(envs * bodies * 4);
    for e in 0..envs {
        let origin = [2.0 * (e % 16) as f32, 2.0 * (e / 16) as f32];
        for b in 0..bodies {
            let ph = phase(spec.seed, e as u64, b as u64, 0);
            let s = (std::f32::consts::TAU * 1.1 * t + ph).sin();
            let mut x = origin[0] + 0.3 * t + 0.05 * s;
            let y =
                origin[1] + 0.02 * (b as f32) + 0.03 * (std::f32::consts::TAU * 0.7 * t + ph).cos();
            let z = 1.0 - 0.06 * b as f32 + 0.02 * s;
            if let Some(p) = spec.perturbation
                && step >= p.step
                && e as u32 == p.env
                && b as u32 == p.body
            {
                x += p.delta_m;
            }
            pos.extend([x, y, z]);
            let half = 0.5 * 0.3 * (std::f32::consts::TAU * 0.9 * t + ph).sin();
            quat.extend([0.0, 0.0, half.sin(), half.cos()]);
        }
    }
    (pos, quat)
}

/// A stored-deflate PNG of `w × h` RGB pixels (no compression library needed).
pub fn tiny_png(w: u32, h: u32, rgb: impl Fn(u32, u32) -> [u8; 3]) -> Vec<u8> {
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &byte in data {
            c ^= u32::from(byte);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend((data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend(crc32(&body).to_be_bytes());
    }
    let mut raw = Vec::with_capacity((h * (1 + 3 * w)) as usize);
    for y in 0..h {
        raw.push(0); // filter: none
        for x in 0..w {
            raw.extend(rgb(x, y));
        }
    }
    let mut z = vec![0x78, 0x01];
    let blocks: Vec<&[u8]> = raw.chunks(65_535).collect();
    for (i, block) in blocks.iter().enumerate() {
        z.push(u8::from(i + 1 == blocks.len()));
        let len = block.len() as u16;
        z.extend(len.to_le_bytes());
        z.extend((!len).to_le_bytes());
        z.extend_from_slice(block);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &byte in &raw {
        a = (a + u32::from(byte)) % 65_521;
        b = (b + a) % 65_521;
    }
    z.extend(((b << 16) | a).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1A, b'\n'];
    let mut ihdr = Vec::new();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &z);
    chunk(&mut out, b"IEND", &[]);
    out
}

/// Writes the synthetic recording of `spec` to `path`.
pub fn write_synthetic(
    path: impl AsRef<Path>,
    spec: &SyntheticSpec,
) -> Result<RecordingSummary, RecordingError> {
    write_synthetic_paced(path, spec, Duration::ZERO, &mut |_| {})
}

/// Like [`write_synthetic`], sleeping `step_sleep` after each step and calling `on_flush(step)`
/// after every iteration-boundary flush (the SIGKILL test uses this to know what is durable).
pub fn write_synthetic_paced(
    path: impl AsRef<Path>,
    spec: &SyntheticSpec,
    step_sleep: Duration,
    on_flush: &mut dyn FnMut(u64),
) -> Result<RecordingSummary, RecordingError> {
    let header = synthetic_header(spec);
    let weights = header.term_weights.clone();
    let mut rec = Recorder::create_with_options(path, header, spec.options.clone())?;
    let envs = spec.num_envs as usize;
    let all_envs: Vec<u32> = (0..spec.num_envs).collect();
    rec.log_event(0, &Event::reset(&all_envs))?;
    for step in 0..spec.steps {
        let t_ns = step_time_ns(step, spec.dt_secs);
        let t = (step as f64 * spec.dt_secs) as f32;
        let (pos, quat) = body_poses(spec, step);
        rec.log_bodies(t_ns, &pos, &quat)?;

        let terms = spec.num_terms as usize;
        let raw: Vec<f32> = (0..envs * terms)
            .map(|i| {
                let ph = phase(spec.seed, (i / terms) as u64, (i % terms) as u64, 1);
                (0.5 + 0.5 * (std::f32::consts::TAU * 0.5 * t + ph).sin()).exp() - 1.0
            })
            .collect();
        rec.log_reward_terms(t_ns, &raw, &weights)?;

        let nl = spec.num_landmarks as usize;
        let landmark: Vec<f32> = (0..envs * nl)
            .map(|i| {
                (-(0.1 * (i % nl) as f32)
                    - 0.2 * (t + phase(spec.seed, (i / nl) as u64, 0, 2)).sin().abs())
                .exp()
            })
            .collect();
        rec.log_landmark_rewards(t_ns, spec.num_landmarks, &landmark)?;

        if spec.mpc_every_steps > 0 && step % spec.mpc_every_steps == 0 {
            let (n, nx, nu) = (
                spec.horizon as usize,
                spec.state_dim as usize,
                spec.input_dim as usize,
            );
            let wave = |e: usize, k: usize, j: usize, salt: u64| {
                let ph = phase(spec.seed, e as u64, j as u64, salt);
                (0.07 * k as f32 + t + ph).sin()
            };
            let states: Vec<f32> = (0..envs * (n + 1) * nx)
                .map(|i| wave(i / ((n + 1) * nx), (i / nx) % (n + 1), i % nx, 3))
                .collect();
            let inputs: Vec<f32> = (0..envs * n * nu)
                .map(|i| 400.0 * wave(i / (n * nu), (i / nu) % n, i % nu, 4))
                .collect();
            let landmarks: Vec<f32> = (0..envs * nl * nx)
                .map(|i| wave(i / (nl * nx), 2 * ((i / nx) % nl), i % nx, 3))
                .collect();
            let status: Vec<SolveStatus> = (0..envs)
                .map(|e| {
                    if (e as u64 + step) % 7 == 3 {
                        SolveStatus::MaxIterations
                    } else {
                        SolveStatus::Solved
                    }
                })
                .collect();
            let iterations: Vec<u32> = (0..envs)
                .map(|e| 10 + ((e as u64 * 3 + step) % 20) as u32)
                .collect();
            let primal: Vec<f32> = (0..envs).map(|e| 1e-4 * (1.0 + e as f32)).collect();
            let dual: Vec<f32> = (0..envs).map(|e| 2e-4 * (1.0 + e as f32)).collect();
            rec.log_mpc_plans(
                t_ns,
                &PlanBatch {
                    horizon: spec.horizon,
                    state_dim: spec.state_dim,
                    input_dim: spec.input_dim,
                    num_landmarks: spec.num_landmarks,
                    env_ids: &all_envs,
                    predicted_states: &states,
                    predicted_inputs: &inputs,
                    landmarks: &landmarks,
                    status: &status,
                    iterations: &iterations,
                    primal_residual: &primal,
                    dual_residual: &dual,
                },
            )?;
        }

        if step == 30 {
            rec.log_event(
                t_ns,
                &Event::push(&[envs.saturating_sub(1) as u32], "pelvis", [80.0, 0.0, 0.0]),
            )?;
        }
        if step == 45 {
            rec.log_event(
                t_ns,
                &Event::param_edit("reward.mpc_com.weight", "0.75", "1.0"),
            )?;
        }
        if step == 100 {
            rec.log_event(t_ns, &Event::nan_detected("mpc.admm", &[1]))?;
        }
        if spec.scene_every_steps > 0 && step % spec.scene_every_steps == 0 {
            let p = |i: usize| {
                [
                    pos.get(i).copied().unwrap_or(0.0),
                    pos.get(i + 1).copied().unwrap_or(0.0),
                    pos.get(i + 2).copied().unwrap_or(0.0),
                ]
            };
            let pelvis = p(0);
            let red = Rgba([0.9, 0.2, 0.2, 1.0]);
            let blue = Rgba([0.2, 0.4, 0.9, 0.8]);
            let entities = vec![SceneEntityInput {
                id: "env0/overlay".into(),
                primitives: vec![
                    ScenePrimitive::Arrow {
                        start_m: [pelvis[0], pelvis[1], 0.0],
                        end_m: [pelvis[0], pelvis[1], 0.4],
                        shaft_diameter_m: 0.02,
                        color: red,
                    },
                    ScenePrimitive::Line {
                        points_m: (0..=spec.horizon)
                            .map(|k| [pelvis[0] + 0.02 * k as f32, pelvis[1], pelvis[2]])
                            .collect(),
                        thickness_m: 0.01,
                        color: blue,
                    },
                    ScenePrimitive::Cube {
                        center_m: [pelvis[0] + 1.0, pelvis[1], 0.25],
                        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                        size_m: [0.5; 3],
                        color: blue,
                    },
                    ScenePrimitive::Sphere {
                        center_m: pelvis,
                        size_m: [0.1; 3],
                        color: red,
                    },
                    ScenePrimitive::Cylinder {
                        center_m: p(3),
                        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                        size_m: [0.08, 0.08, 0.3],
                        color: blue,
                    },
                ],
            }];
            rec.log_scene(t_ns, &entities)?;
        }
        if spec.frame_every_steps > 0 && step % spec.frame_every_steps == 0 {
            let shade = (step % 256) as u8;
            let png = tiny_png(8, 6, |x, y| [shade, (x * 30) as u8, (y * 40) as u8]);
            rec.log_frame_png(t_ns, "camera", &png)?;
        }
        if spec.steps_per_iteration > 0 && (step + 1) % spec.steps_per_iteration == 0 {
            let iteration = (step + 1) / spec.steps_per_iteration - 1;
            let metrics = IterationMetrics {
                iteration,
                env_steps: (step + 1) * spec.num_envs as u64,
                mean_episode_return: 10.0 + iteration as f64,
                mean_episode_length: 24.0,
                policy_loss: -0.01 / (1.0 + iteration as f64),
                value_loss: 1.0 / (1.0 + iteration as f64),
                entropy: 1.5 - 0.01 * iteration as f64,
                approx_kl: 0.008,
                learning_rate: 3e-4,
                extra: vec![Scalar {
                    name: "clip_fraction".into(),
                    value: 0.1,
                }],
            };
            rec.log_iteration(t_ns, &metrics)?;
            rec.log_event(
                t_ns,
                &Event::checkpoint(&format!("checkpoints/iter{iteration}.safetensors")),
            )?;
            rec.flush()?;
            on_flush(step);
        }
        if !step_sleep.is_zero() {
            std::thread::sleep(step_sleep);
        }
    }
    rec.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_has_valid_crc_and_adler() {
        // 1×1 white pixel: hand-checkable raw stream [0, 255, 255, 255].
        let png = tiny_png(1, 1, |_, _| [255, 255, 255]);
        assert_eq!(
            &png[..8],
            &[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1A, b'\n']
        );
        // Adler-32 of [0, 255, 255, 255]: a = 1 + 765 = 766, b = 1 + 256 + 511 + 766 = 1534.
        let adler = ((1534u32) << 16) | 766;
        let idat_end = png.len() - 12 - 4; // IEND chunk is 12 bytes, then the IDAT CRC
        assert_eq!(&png[idat_end - 4..idat_end], &adler.to_be_bytes());
        // CRC-32 of "IEND" is the well-known AE 42 60 82.
        assert_eq!(&png[png.len() - 4..], &[0xAE, 0x42, 0x60, 0x82]);
    }

    #[test]
    fn perturbation_changes_one_value_from_its_step_on() {
        let base = SyntheticSpec::default();
        let p = Perturbation {
            step: 10,
            env: 2,
            body: 1,
            delta_m: 0.5,
        };
        let pert = SyntheticSpec {
            perturbation: Some(p),
            ..base.clone()
        };
        for step in [0, 9, 10, 50] {
            let (a, _) = body_poses(&base, step);
            let (b, _) = body_poses(&pert, step);
            let changed: Vec<usize> = (0..a.len()).filter(|&i| a[i] != b[i]).collect();
            if step < 10 {
                assert!(changed.is_empty());
            } else {
                let index = (2 * base.bodies_per_env as usize + 1) * 3;
                assert_eq!(changed, vec![index]);
                assert!((b[index] - a[index] - 0.5).abs() < 1e-5);
            }
        }
    }
}
