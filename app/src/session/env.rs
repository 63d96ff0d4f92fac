//! What the session drives: the [`SessionEnv`] trait, and [`StandEnv`], the built-in standing
//! humanoid that holds its pose under a PD law on a linear inverted pendulum.

use std::sync::Arc;

use glam::{Quat, Vec2, Vec3};

use super::SessionError;
use super::frame::{BodyVisual, Frame, Landmark, PlanView, SolverView};
use super::params::{ParamClass, ParamSpec};
use crate::render::{Pose, Rgba, Shape};

/// Inputs of one control step, gathered by the session at the step boundary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepInputs {
    /// Command velocity for every env: forward and lateral speed in the heading frame (m/s) and
    /// yaw rate (rad/s).
    pub command_twist: [f32; 3],
    /// Horizontal impulses `(env, impulse)` applied at the start of this step.
    pub impulses_n_s: Vec<(u32, Vec3)>,
    /// The env the viewer has selected (a training env applies the command to it only).
    pub selected_env: u32,
}

/// A batch of envs the session can drive. Implementations keep all state behind this trait so
/// the GUI, the CLI and a later web front end see the same thing.
pub trait SessionEnv: Send {
    /// Task name.
    fn name(&self) -> &str;
    /// Number of envs.
    fn num_envs(&self) -> u32;
    /// Control period.
    fn control_dt_secs(&self) -> f64;
    /// Visuals of one env's bodies (the same for every env).
    fn bodies(&self) -> Arc<Vec<BodyVisual>>;
    /// Reward term names, in plot order.
    fn term_names(&self) -> Arc<Vec<String>>;
    /// The tunable parameters with current values.
    fn params(&self) -> Vec<ParamSpec>;
    /// Apply a value the session has validated against [`SessionEnv::params`]; called only at
    /// a step boundary.
    fn set_param(&mut self, path: &str, value: f64) -> Result<(), SessionError>;
    /// Reset every env with a seed (same seed, same state).
    fn reset(&mut self, seed: u64);
    /// Advance one control step.
    fn step(&mut self, inputs: &StepInputs);
    /// Write poses, terms, landmarks, plan and solver status into `frame`.
    fn write_frame(&self, selected_env: u32, frame: &mut Frame);
    /// True when the env cannot step any more (a training run that ended); the session then
    /// stays paused. Default: never.
    fn is_finished(&self) -> bool {
        false
    }
    /// Why [`SessionEnv::reset`] is refused, if it is (a training env: the trainer owns episode
    /// resets). Default: resets are allowed.
    fn reset_refusal(&self) -> Option<String> {
        None
    }
    /// Shortest interval between published frames this env wants while running (building a
    /// frame costs a training env a trip to its trainer thread). Default: no extra limit.
    fn min_publish_interval_secs(&self) -> f64 {
        0.0
    }
}

/// Gravity.
pub const GRAVITY_MPS2: f32 = 9.81;

/// Settings of [`StandEnv`], all live-editable through their parameter paths.
#[derive(Debug, Clone, PartialEq)]
pub struct StandConfig {
    /// `env.num_envs` (Restart; default 16).
    pub num_envs: u32,
    /// `sim.control_dt_secs` (Rebuild; default 0.02 s = 50 Hz).
    pub control_dt_secs: f32,
    /// Physics substeps per control step (default 4).
    pub substeps: u32,
    /// CoM height of the pendulum (default 1.0 m, the humanoid's pelvis-torso centre).
    pub com_height_m: f32,
    /// Body mass (default 60 kg; turns push impulses into velocity changes).
    pub mass_kg: f32,
    /// `pd.kp_per_s2`: stiffness of the balance law (Live; default 40, above g/h ≈ 9.8 so the
    /// pendulum is stable).
    pub kp_per_s2: f32,
    /// `pd.kd_per_s`: damping of the balance law (Live; default 8).
    pub kd_per_s: f32,
    /// `perturbation.accel_std_mps2`: std of a random horizontal CoM acceleration per substep
    /// (Live; default 0.5).
    pub perturbation_std_mps2: f32,
    /// `mpc.horizon_steps`: plan length (Rebuild; default 25 steps = 0.5 s).
    pub horizon_steps: u32,
    /// `mpc.landmark_sigma_m`: width of the landmark reward (Live; default 0.05 m).
    pub landmark_sigma_m: f32,
    /// Weights of the reward terms `upright`, `effort`, `mpc_landmark` (Live; defaults 1.0,
    /// −0.01, 0.5).
    pub term_weights: [f32; 3],
}

impl Default for StandConfig {
    fn default() -> Self {
        Self {
            num_envs: 16,
            control_dt_secs: 0.02,
            substeps: 4,
            com_height_m: 1.0,
            mass_kg: 60.0,
            kp_per_s2: 40.0,
            kd_per_s: 8.0,
            perturbation_std_mps2: 0.5,
            horizon_steps: 25,
            landmark_sigma_m: 0.05,
            term_weights: [1.0, -0.01, 0.5],
        }
    }
}

/// Plan stages of the three landmarks as fractions of the horizon, and their weights.
const LANDMARKS: [(f32, f32); 3] = [(1.0 / 3.0, 0.5), (2.0 / 3.0, 0.3), (1.0, 0.2)];
const TERM_NAMES: [&str; 3] = ["upright", "effort", "mpc_landmark"];
/// A lean beyond this counts as a fall and resets that env.
const FALL_LEAN_M: f32 = 0.5;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct EnvState {
    base_m: Vec2,
    heading_rad: f32,
    lean_m: Vec2,
    lean_vel_mps: Vec2,
    last_control_mps2: Vec2,
    rng: u64,
}

/// A row of humanoids standing on flat ground, each a linear inverted pendulum
/// `ẍ = (g/h) x − u` with the balance law `u = kp x + kd ẋ`, random horizontal disturbances,
/// pushes and a kinematic base that follows the command velocity. Its plan is the closed-loop
/// prediction of the lean over the horizon; landmarks sit at ⅓, ⅔ and the end of it and reward
/// staying upright there.
#[derive(Debug, Clone)]
pub struct StandEnv {
    config: StandConfig,
    envs: Vec<EnvState>,
    raw: Vec<f32>,
    landmark_rewards: Vec<f32>,
    bodies: Arc<Vec<BodyVisual>>,
    body_offsets: Vec<(Vec3, bool)>,
    term_names: Arc<Vec<String>>,
    seed: u64,
    falls: u64,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform01(state: &mut u64) -> f32 {
    // 24 random bits → [0, 1).
    (splitmix64(state) >> 40) as f32 / (1u64 << 24) as f32
}

fn gaussian(state: &mut u64) -> f32 {
    let u1 = uniform01(state).max(1e-7);
    let u2 = uniform01(state);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

impl StandEnv {
    /// Build with a config and seed; every env starts with a small random lean.
    pub fn new(config: StandConfig, seed: u64) -> Self {
        let (bodies, body_offsets) = humanoid_bodies();
        let mut env = Self {
            config,
            envs: Vec::new(),
            raw: Vec::new(),
            landmark_rewards: Vec::new(),
            bodies: Arc::new(bodies),
            body_offsets,
            term_names: Arc::new(TERM_NAMES.iter().map(|s| (*s).to_owned()).collect()),
            seed,
            falls: 0,
        };
        env.reset(seed);
        env
    }

    /// The current config.
    pub fn config(&self) -> &StandConfig {
        &self.config
    }

    /// Falls (leans beyond 0.5 m, which reset that env) since construction.
    pub fn falls(&self) -> u64 {
        self.falls
    }

    /// Lean of one env (CoM offset from the feet, horizontal).
    pub fn lean_m(&self, env: u32) -> Option<Vec2> {
        self.envs.get(env as usize).map(|e| e.lean_m)
    }

    fn reset_env(&self, env: u32, seed: u64) -> EnvState {
        let mut rng = seed ^ (u64::from(env) + 1).wrapping_mul(0xA076_1D64_78BD_642F);
        let lean = Vec2::new(uniform01(&mut rng) - 0.5, uniform01(&mut rng) - 0.5) * 0.04;
        EnvState {
            lean_m: lean,
            rng,
            ..EnvState::default()
        }
    }

    /// Closed-loop acceleration of the lean.
    fn control(&self, lean: Vec2, vel: Vec2) -> Vec2 {
        self.config.kp_per_s2 * lean + self.config.kd_per_s * vel
    }

    /// Predicted lean at every plan stage `0..=horizon` from the current state, noise-free.
    fn predict(&self, s: &EnvState, out: &mut Vec<Vec2>) {
        out.clear();
        let dt = self.config.control_dt_secs / self.config.substeps.max(1) as f32;
        let w2 = GRAVITY_MPS2 / self.config.com_height_m;
        let (mut x, mut v) = (s.lean_m, s.lean_vel_mps);
        out.push(x);
        for _ in 0..self.config.horizon_steps {
            for _ in 0..self.config.substeps.max(1) {
                let a = w2 * x - self.control(x, v);
                v += a * dt;
                x += v * dt;
            }
            out.push(x);
        }
    }

    fn landmark_stage(&self, fraction: f32) -> usize {
        ((self.config.horizon_steps as f32 * fraction).round() as usize)
            .clamp(1, self.config.horizon_steps as usize)
    }

    fn world_com(&self, s: &EnvState, stage: usize, lean: Vec2, twist: [f32; 3]) -> Vec3 {
        // The base keeps the current command over the horizon.
        let t = stage as f32 * self.config.control_dt_secs;
        let (sin_h, cos_h) = s.heading_rad.sin_cos();
        let v = Vec2::new(
            cos_h * twist[0] - sin_h * twist[1],
            sin_h * twist[0] + cos_h * twist[1],
        );
        let base = s.base_m + v * t;
        Vec3::new(base.x + lean.x, base.y + lean.y, self.config.com_height_m)
    }

    fn update_terms(&mut self, env: usize) {
        let Some(s) = self.envs.get(env).copied() else {
            return;
        };
        let mut pred = Vec::with_capacity(self.config.horizon_steps as usize + 1);
        self.predict(&s, &mut pred);
        let sigma = self.config.landmark_sigma_m.max(1e-6);
        let mut landmark_total = 0.0;
        let mut weight_total = 0.0;
        for (j, (fraction, weight)) in LANDMARKS.iter().enumerate() {
            let stage = self.landmark_stage(*fraction);
            let err = pred.get(stage).map_or(0.0, |x| x.length());
            let r = (-(err / sigma).powi(2)).exp();
            if let Some(slot) = self.landmark_rewards.get_mut(env * LANDMARKS.len() + j) {
                *slot = r;
            }
            landmark_total += weight * r;
            weight_total += weight;
        }
        let upright = (-(s.lean_m.length() / sigma).powi(2)).exp();
        let effort = s.last_control_mps2.length_squared();
        let row = [upright, effort, landmark_total / weight_total];
        if let Some(out) = self
            .raw
            .get_mut(env * TERM_NAMES.len()..(env + 1) * TERM_NAMES.len())
        {
            out.copy_from_slice(&row);
        }
    }

    fn resize_buffers(&mut self) {
        let n = self.config.num_envs as usize;
        self.raw = vec![0.0; n * TERM_NAMES.len()];
        self.landmark_rewards = vec![0.0; n * LANDMARKS.len()];
    }

    fn param_table(
        &self,
    ) -> Vec<(
        &'static str,
        ParamClass,
        f64,
        f64,
        &'static str,
        bool,
        f64,
        &'static str,
    )> {
        let c = &self.config;
        vec![
            (
                "rewards.upright.weight",
                ParamClass::Live,
                0.0,
                5.0,
                "",
                false,
                f64::from(c.term_weights[0]),
                "weight of exp(-(lean/sigma)^2)",
            ),
            (
                "rewards.effort.weight",
                ParamClass::Live,
                -1.0,
                0.0,
                "",
                false,
                f64::from(c.term_weights[1]),
                "weight of |u|^2 (balance acceleration)",
            ),
            (
                "rewards.mpc_landmark.weight",
                ParamClass::Live,
                0.0,
                5.0,
                "",
                false,
                f64::from(c.term_weights[2]),
                "weight of the landmark reward",
            ),
            (
                "pd.kp_per_s2",
                ParamClass::Live,
                0.0,
                200.0,
                "1/s^2",
                false,
                f64::from(c.kp_per_s2),
                "balance stiffness (stable above g/h)",
            ),
            (
                "pd.kd_per_s",
                ParamClass::Live,
                0.0,
                50.0,
                "1/s",
                false,
                f64::from(c.kd_per_s),
                "balance damping",
            ),
            (
                "perturbation.accel_std_mps2",
                ParamClass::Live,
                0.0,
                10.0,
                "m/s^2",
                false,
                f64::from(c.perturbation_std_mps2),
                "std of the random CoM acceleration",
            ),
            (
                "mpc.landmark_sigma_m",
                ParamClass::Live,
                0.005,
                1.0,
                "m",
                false,
                f64::from(c.landmark_sigma_m),
                "width of the landmark and upright rewards",
            ),
            (
                "mpc.horizon_steps",
                ParamClass::Rebuild,
                2.0,
                200.0,
                "steps",
                true,
                f64::from(c.horizon_steps),
                "plan length",
            ),
            (
                "sim.control_dt_secs",
                ParamClass::Rebuild,
                0.005,
                0.1,
                "s",
                false,
                f64::from(c.control_dt_secs),
                "control period",
            ),
            (
                "env.num_envs",
                ParamClass::Restart,
                1.0,
                1024.0,
                "",
                true,
                f64::from(c.num_envs),
                "number of envs",
            ),
        ]
    }
}

impl SessionEnv for StandEnv {
    fn name(&self) -> &str {
        "stand"
    }

    fn num_envs(&self) -> u32 {
        self.config.num_envs
    }

    fn control_dt_secs(&self) -> f64 {
        f64::from(self.config.control_dt_secs)
    }

    fn bodies(&self) -> Arc<Vec<BodyVisual>> {
        Arc::clone(&self.bodies)
    }

    fn term_names(&self) -> Arc<Vec<String>> {
        Arc::clone(&self.term_names)
    }

    fn params(&self) -> Vec<ParamSpec> {
        self.param_table()
            .into_iter()
            .map(
                |(path, class, min, max, unit, integer, value, doc)| ParamSpec {
                    path: path.to_owned(),
                    class,
                    min,
                    max,
                    unit: unit.to_owned(),
                    integer,
                    value,
                    doc: doc.to_owned(),
                },
            )
            .collect()
    }

    fn set_param(&mut self, path: &str, value: f64) -> Result<(), SessionError> {
        let v = value as f32;
        let c = &mut self.config;
        match path {
            "rewards.upright.weight" => c.term_weights[0] = v,
            "rewards.effort.weight" => c.term_weights[1] = v,
            "rewards.mpc_landmark.weight" => c.term_weights[2] = v,
            "pd.kp_per_s2" => c.kp_per_s2 = v,
            "pd.kd_per_s" => c.kd_per_s = v,
            "perturbation.accel_std_mps2" => c.perturbation_std_mps2 = v,
            "mpc.landmark_sigma_m" => c.landmark_sigma_m = v,
            // Rebuild: the plan buffers are re-allocated on the next prediction; state is kept.
            "mpc.horizon_steps" => c.horizon_steps = value as u32,
            "sim.control_dt_secs" => c.control_dt_secs = v,
            "env.num_envs" => {
                c.num_envs = value as u32;
                self.resize_buffers();
                let seed = self.seed;
                self.reset(seed);
            }
            _ => {
                return Err(SessionError::UnknownParam {
                    path: path.to_owned(),
                });
            }
        }
        for env in 0..self.envs.len() {
            self.update_terms(env);
        }
        Ok(())
    }

    fn reset(&mut self, seed: u64) {
        self.seed = seed;
        self.resize_buffers();
        self.envs = (0..self.config.num_envs)
            .map(|e| self.reset_env(e, seed))
            .collect();
        for env in 0..self.envs.len() {
            self.update_terms(env);
        }
    }

    fn step(&mut self, inputs: &StepInputs) {
        let substeps = self.config.substeps.max(1);
        let dt = self.config.control_dt_secs / substeps as f32;
        let w2 = GRAVITY_MPS2 / self.config.com_height_m;
        let mass = self.config.mass_kg.max(1e-3);
        for (env, impulse) in &inputs.impulses_n_s {
            if let Some(s) = self.envs.get_mut(*env as usize) {
                s.lean_vel_mps += impulse.truncate() / mass;
            }
        }
        let [vx, vy, yaw_rate] = inputs.command_twist;
        for i in 0..self.envs.len() {
            let Some(mut s) = self.envs.get(i).copied() else {
                continue;
            };
            for _ in 0..substeps {
                let u = self.control(s.lean_m, s.lean_vel_mps);
                let noise = Vec2::new(gaussian(&mut s.rng), gaussian(&mut s.rng))
                    * self.config.perturbation_std_mps2;
                let a = w2 * s.lean_m - u + noise;
                s.lean_vel_mps += a * dt;
                s.lean_m += s.lean_vel_mps * dt;
                s.last_control_mps2 = u;
                let (sin_h, cos_h) = s.heading_rad.sin_cos();
                s.base_m += Vec2::new(cos_h * vx - sin_h * vy, sin_h * vx + cos_h * vy) * dt;
                s.heading_rad += yaw_rate * dt;
            }
            if !(s.lean_m.length() < FALL_LEAN_M) {
                // Fell (or went non-finite): stand this env up again where it is.
                self.falls += 1;
                let fresh = self.reset_env(i as u32, s.rng);
                s = EnvState {
                    base_m: s.base_m,
                    heading_rad: s.heading_rad,
                    ..fresh
                };
            }
            if let Some(slot) = self.envs.get_mut(i) {
                *slot = s;
            }
            self.update_terms(i);
        }
    }

    fn write_frame(&self, selected_env: u32, frame: &mut Frame) {
        let n_bodies = self.body_offsets.len();
        frame.body_poses.clear();
        frame.body_poses.reserve(self.envs.len() * n_bodies);
        for s in &self.envs {
            let world_from_base = Pose {
                translation_m: Vec3::new(s.base_m.x, s.base_m.y, 0.0),
                rotation: Quat::from_rotation_z(s.heading_rad),
            };
            // Tilt the body about the feet so the CoM sits over `lean` (in the world frame).
            let lean_len = s.lean_m.length();
            let tilt = if lean_len > 1e-9 {
                let axis = Vec3::new(-s.lean_m.y, s.lean_m.x, 0.0) / lean_len;
                Quat::from_axis_angle(axis, (lean_len / self.config.com_height_m).atan())
            } else {
                Quat::IDENTITY
            };
            for (offset, tilts) in &self.body_offsets {
                let local = world_from_base.rotation * *offset;
                let (rot, pos) = if *tilts {
                    (tilt, tilt * local)
                } else {
                    (Quat::IDENTITY, local)
                };
                frame.body_poses.push(Pose {
                    translation_m: world_from_base.translation_m + pos,
                    rotation: rot * world_from_base.rotation,
                });
            }
        }
        frame.term_weights = self.config.term_weights.to_vec();
        frame.term_raw.clone_from(&self.raw);
        frame.landmark_rewards.clone_from(&self.landmark_rewards);
        frame.landmarks_per_env = LANDMARKS.len() as u32;
        frame.plan = PlanView::default();
        frame.solver = None;
        let Some(s) = self.envs.get(selected_env as usize) else {
            return;
        };
        let started = std::time::Instant::now();
        let mut pred = Vec::new();
        self.predict(s, &mut pred);
        let twist = frame.command_twist;
        frame.plan.com_path_m = pred
            .iter()
            .enumerate()
            .map(|(k, x)| self.world_com(s, k, *x, twist))
            .collect();
        let sigma = self.config.landmark_sigma_m.max(1e-6);
        for (fraction, weight) in LANDMARKS {
            let stage = self.landmark_stage(fraction);
            let lean = pred.get(stage).copied().unwrap_or_default();
            let err = lean.length();
            frame.plan.landmarks.push(Landmark {
                stage: stage as u32,
                position_m: self.world_com(s, stage, lean, twist),
                weight,
                error_m: err,
                reward: (-(err / sigma).powi(2)).exp(),
            });
        }
        let (sin_h, cos_h) = s.heading_rad.sin_cos();
        let side = Vec2::new(-sin_h, cos_h) * 0.1;
        let mass = self.config.mass_kg;
        let next_u = pred
            .get(1)
            .map_or(Vec2::ZERO, |x| self.control(*x, s.lean_vel_mps));
        for foot in [s.base_m + side, s.base_m - side] {
            let at = Vec3::new(foot.x, foot.y, 0.0);
            frame.plan.footholds_m.push(at);
            // Each foot carries half the weight plus half the horizontal balance force.
            let measured = Vec3::new(
                0.5 * mass * s.last_control_mps2.x,
                0.5 * mass * s.last_control_mps2.y,
                0.5 * mass * GRAVITY_MPS2,
            );
            let planned = Vec3::new(
                0.5 * mass * next_u.x,
                0.5 * mass * next_u.y,
                0.5 * mass * GRAVITY_MPS2,
            );
            frame.plan.measured_forces_n.push((at, measured));
            frame.plan.planned_forces_n.push((at, planned));
        }
        frame.solver = Some(SolverView {
            solver: "closed-loop LIP rollout".to_owned(),
            status: "Solved".to_owned(),
            iterations: 0,
            solve_time_secs: started.elapsed().as_secs_f64(),
        });
    }
}

/// Fifteen bodies of a humanoid: offsets of each body in the base frame and whether it tilts
/// with the upper body (the feet stay flat).
fn humanoid_bodies() -> (Vec<BodyVisual>, Vec<(Vec3, bool)>) {
    let skin = Rgba::from_srgb8(214, 200, 186);
    let suit = Rgba::from_srgb8(70, 110, 170);
    let dark = Rgba::from_srgb8(60, 60, 70);
    let capsule = |r: f32, h: f32| Shape::Capsule {
        radius_m: r,
        half_height_m: h,
    };
    let mut bodies = Vec::new();
    let mut offsets = Vec::new();
    let mut add = |name: &str, shape: Shape, offset: Vec3, color: Rgba, tilts: bool| {
        bodies.push(BodyVisual {
            name: name.to_owned(),
            shape,
            body_from_shape: Pose::IDENTITY,
            color,
        });
        offsets.push((offset, tilts));
    };
    for (side, y) in [("l", 0.1f32), ("r", -0.1)] {
        add(
            &format!("foot_{side}"),
            Shape::Box {
                half_extents_m: Vec3::new(0.1, 0.05, 0.03),
            },
            Vec3::new(0.03, y, 0.03),
            dark,
            false,
        );
        add(
            &format!("shin_{side}"),
            capsule(0.05, 0.17),
            Vec3::new(0.0, y, 0.28),
            suit,
            true,
        );
        add(
            &format!("thigh_{side}"),
            capsule(0.065, 0.17),
            Vec3::new(0.0, y, 0.68),
            suit,
            true,
        );
    }
    add(
        "pelvis",
        Shape::Box {
            half_extents_m: Vec3::new(0.1, 0.15, 0.07),
        },
        Vec3::new(0.0, 0.0, 0.93),
        dark,
        true,
    );
    add(
        "torso",
        capsule(0.13, 0.15),
        Vec3::new(0.0, 0.0, 1.2),
        suit,
        true,
    );
    add(
        "head",
        Shape::Sphere { radius_m: 0.11 },
        Vec3::new(0.0, 0.0, 1.56),
        skin,
        true,
    );
    for (side, y) in [("l", 0.23f32), ("r", -0.23)] {
        add(
            &format!("upper_arm_{side}"),
            capsule(0.045, 0.12),
            Vec3::new(0.0, y, 1.22),
            suit,
            true,
        );
        add(
            &format!("forearm_{side}"),
            capsule(0.04, 0.11),
            Vec3::new(0.0, y, 0.96),
            skin,
            true,
        );
        add(
            &format!("hand_{side}"),
            Shape::Sphere { radius_m: 0.045 },
            Vec3::new(0.0, y, 0.8),
            skin,
            true,
        );
    }
    (bodies, offsets)
}
