//! [`SimStandEnv`]: a `mpcrl-sim` [`BatchSim`] robot holding its default pose under its joint PD
//! gains (zero actions), with optional random velocity kicks and GUI pushes. No policy and no
//! planner yet: the command velocity is shown but not followed, and there are no landmarks.

use std::sync::Arc;

use glam::{Quat, Vec3};
use mpcrl_sim::{BatchSim, Push, RobotModel, ShapeKind, SimConfig};

use super::SessionError;
use super::env::{SessionEnv, StepInputs};
use super::frame::{BodyVisual, Frame};
use super::params::{ParamClass, ParamSpec};
use crate::render::{Pose, Rgba, Shape};

/// Seconds between two random kicks when `perturbation.kick_speed_mps` > 0.
pub const KICK_INTERVAL_SECS: f64 = 2.0;
const TERM_NAMES: [&str; 2] = ["upright", "base_height"];

/// A batch of one sim robot standing under PD.
pub struct SimStandEnv {
    name: String,
    model: Arc<RobotModel>,
    sim: BatchSim,
    seed: u64,
    num_envs: u32,
    kick_speed_mps: f32,
    rng: u64,
    since_kick_secs: f64,
    actions: Vec<f32>,
    visuals: Arc<Vec<BodyVisual>>,
    /// Body index of every visual.
    visual_body: Vec<usize>,
    term_names: Arc<Vec<String>>,
    raw: Vec<f32>,
    last_error: Option<String>,
}

impl std::fmt::Debug for SimStandEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimStandEnv")
            .field("name", &self.name)
            .field("num_envs", &self.num_envs)
            .finish_non_exhaustive()
    }
}

fn sim_err(e: impl std::fmt::Display) -> SessionError {
    SessionError::Env {
        reason: e.to_string(),
    }
}

/// A sim pose (`a_from_b`, quaternion `[x, y, z, w]`) as a render pose.
pub fn to_pose(p: &mpcrl_sim::Pose3) -> Pose {
    let [x, y, z, w] = p.rotation_xyzw;
    Pose {
        translation_m: Vec3::from(p.translation_m),
        rotation: Quat::from_xyzw(x, y, z, w).normalize(),
    }
}

/// The visual shapes of a robot model (`visual` shapes of every body, root shape named
/// `pelvis` so overlays and picking find it) and the body index of each.
pub fn visuals_of(model: &RobotModel) -> (Vec<BodyVisual>, Vec<usize>) {
    let mut visuals = Vec::new();
    let mut visual_body = Vec::new();
    for (i, body) in model.bodies.iter().enumerate() {
        for shape in body.shapes.iter().filter(|s| s.visual) {
            let kind = match shape.kind {
                ShapeKind::Box { half_extents_m } => Shape::Box {
                    half_extents_m: Vec3::from(half_extents_m),
                },
                ShapeKind::Sphere { radius_m } => Shape::Sphere { radius_m },
                ShapeKind::Capsule {
                    radius_m,
                    half_length_m,
                } => Shape::Capsule {
                    radius_m,
                    half_height_m: half_length_m,
                },
                ShapeKind::Cylinder {
                    radius_m,
                    half_length_m,
                } => Shape::Cylinder {
                    radius_m,
                    half_height_m: half_length_m,
                },
            };
            // The root body's first shape is named `pelvis` so overlays and picking find it.
            let name = if visual_body.is_empty() {
                "pelvis".to_owned()
            } else {
                format!("{}/{}", body.name, shape.name)
            };
            visuals.push(BodyVisual {
                name,
                shape: kind,
                body_from_shape: to_pose(&shape.body_from_shape),
                color: Rgba(shape.rgba),
            });
            visual_body.push(i);
        }
    }
    (visuals, visual_body)
}

impl SimStandEnv {
    /// `robot`: `biped` or `themis` (the models shipped with `mpcrl-sim`).
    pub fn new(robot: &str, num_envs: u32, seed: u64) -> Result<Self, SessionError> {
        let model = match robot {
            "biped" => mpcrl_sim::robots::biped(),
            "themis" => mpcrl_sim::robots::themis(),
            _ => {
                return Err(SessionError::UnknownTask {
                    task: robot.to_owned(),
                    known: "biped, themis".into(),
                });
            }
        }
        .map_err(sim_err)?;
        let model = Arc::new(model);
        let sim = BatchSim::new(
            Arc::clone(&model),
            SimConfig::default(),
            num_envs as usize,
            seed,
        )
        .map_err(sim_err)?;
        let (visuals, visual_body) = visuals_of(&model);
        let nj = model.joints.len();
        let mut env = Self {
            name: format!("{robot}-stand"),
            model,
            sim,
            seed,
            num_envs,
            kick_speed_mps: 0.0,
            rng: seed ^ 0x5EED,
            since_kick_secs: 0.0,
            actions: vec![0.0; nj * num_envs as usize],
            visuals: Arc::new(visuals),
            visual_body,
            term_names: Arc::new(TERM_NAMES.iter().map(|s| (*s).to_owned()).collect()),
            raw: vec![0.0; TERM_NAMES.len() * num_envs as usize],
            last_error: None,
        };
        env.update_terms();
        Ok(env)
    }

    /// The last sim error (a failed step is reported, not fatal).
    pub fn last_error(&self) -> Option<&str> {
        self.last_error.as_deref()
    }

    fn update_terms(&mut self) {
        for env in 0..self.num_envs as usize {
            let Some(s) = self.sim.sensors(env) else {
                continue;
            };
            let row = [(-(s.tilt_rad() / 0.1).powi(2)).exp(), s.base_pos_world_m[2]];
            if let Some(out) = self
                .raw
                .get_mut(env * TERM_NAMES.len()..(env + 1) * TERM_NAMES.len())
            {
                out.copy_from_slice(&row);
            }
        }
    }

    fn next_unit(&mut self) -> f32 {
        self.rng = self.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 / (1u64 << 24) as f32
    }
}

impl SessionEnv for SimStandEnv {
    fn name(&self) -> &str {
        &self.name
    }

    fn num_envs(&self) -> u32 {
        self.num_envs
    }

    fn control_dt_secs(&self) -> f64 {
        f64::from(self.sim.control_dt_secs())
    }

    fn bodies(&self) -> Arc<Vec<BodyVisual>> {
        Arc::clone(&self.visuals)
    }

    fn term_names(&self) -> Arc<Vec<String>> {
        Arc::clone(&self.term_names)
    }

    fn params(&self) -> Vec<ParamSpec> {
        vec![
            ParamSpec {
                path: "perturbation.kick_speed_mps".into(),
                class: ParamClass::Live,
                min: 0.0,
                max: 2.0,
                unit: "m/s".into(),
                integer: false,
                value: f64::from(self.kick_speed_mps),
                doc: format!("random horizontal base velocity kick every {KICK_INTERVAL_SECS} s"),
            },
            ParamSpec {
                path: "env.num_envs".into(),
                class: ParamClass::Restart,
                min: 1.0,
                max: 1024.0,
                unit: String::new(),
                integer: true,
                value: f64::from(self.num_envs),
                doc: "number of envs".into(),
            },
        ]
    }

    fn set_param(&mut self, path: &str, value: f64) -> Result<(), SessionError> {
        match path {
            "perturbation.kick_speed_mps" => self.kick_speed_mps = value as f32,
            "env.num_envs" => {
                let n = value as u32;
                self.sim = BatchSim::new(
                    Arc::clone(&self.model),
                    SimConfig::default(),
                    n as usize,
                    self.seed,
                )
                .map_err(sim_err)?;
                self.num_envs = n;
                self.actions = vec![0.0; self.model.joints.len() * n as usize];
                self.raw = vec![0.0; TERM_NAMES.len() * n as usize];
                self.update_terms();
            }
            _ => {
                return Err(SessionError::UnknownParam {
                    path: path.to_owned(),
                });
            }
        }
        Ok(())
    }

    fn reset(&mut self, seed: u64) {
        self.seed = seed;
        match BatchSim::new(
            Arc::clone(&self.model),
            SimConfig::default(),
            self.num_envs as usize,
            seed,
        ) {
            Ok(sim) => self.sim = sim,
            Err(e) => self.last_error = Some(e.to_string()),
        }
        self.rng = seed ^ 0x5EED;
        self.since_kick_secs = 0.0;
        self.update_terms();
    }

    fn step(&mut self, inputs: &StepInputs) {
        let mass = self.model.total_mass_kg().max(1e-3);
        for (env, impulse) in &inputs.impulses_n_s {
            let dv = *impulse / mass;
            let push = Push::Velocity {
                delta_linvel_world_mps: [dv.x, dv.y, 0.0],
                delta_angvel_world_radps: [0.0; 3],
            };
            if let Err(e) = self.sim.push(*env as usize, push) {
                self.last_error = Some(e.to_string());
            }
        }
        self.since_kick_secs += self.control_dt_secs();
        if self.kick_speed_mps > 0.0 && self.since_kick_secs >= KICK_INTERVAL_SECS {
            self.since_kick_secs = 0.0;
            for env in 0..self.num_envs as usize {
                let a = std::f32::consts::TAU * self.next_unit();
                let dv = [
                    a.cos() * self.kick_speed_mps,
                    a.sin() * self.kick_speed_mps,
                    0.0,
                ];
                if let Err(e) = self.sim.push(
                    env,
                    Push::Velocity {
                        delta_linvel_world_mps: dv,
                        delta_angvel_world_radps: [0.0; 3],
                    },
                ) {
                    self.last_error = Some(e.to_string());
                }
            }
        }
        if let Err(e) = self.sim.step_actions(&self.actions) {
            self.last_error = Some(e.to_string());
        }
        // Envs that fell or went non-finite stand up again.
        let fallen: Vec<usize> = (0..self.num_envs as usize)
            .filter(|&e| {
                self.sim
                    .sensors(e)
                    .is_some_and(|s| s.non_finite || s.tilt_rad() > 1.0)
            })
            .collect();
        if !fallen.is_empty() {
            if let Err(e) = self.sim.reset_envs(&fallen) {
                self.last_error = Some(e.to_string());
            }
        }
        self.update_terms();
    }

    fn write_frame(&self, _selected_env: u32, frame: &mut Frame) {
        frame.body_poses.clear();
        for env in 0..self.num_envs as usize {
            let poses = self.sim.body_poses(env).unwrap_or(&[]);
            for &b in &self.visual_body {
                frame
                    .body_poses
                    .push(poses.get(b).map_or(Pose::IDENTITY, to_pose));
            }
        }
        frame.term_weights = vec![1.0; TERM_NAMES.len()];
        frame.term_raw.clone_from(&self.raw);
        frame.landmark_rewards.clear();
        frame.landmarks_per_env = 0;
        frame.plan = Default::default();
        frame.solver = None;
        if frame.last_error.is_none() {
            frame.last_error.clone_from(&self.last_error);
        }
    }
}
