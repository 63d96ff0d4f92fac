//! [`BatchSim`]: N independent rapier worlds (one robot each) stepped in parallel with rayon.
//!
//! Every env owns its world and its RNG, and nothing is shared while stepping, so the result
//! for a seed is bit-identical for any thread count.

use std::sync::Arc;

use rayon::prelude::*;

use crate::config::SimConfig;
use crate::error::SimError;
use crate::math::Pose3;
use crate::model::RobotModel;
use crate::rng::Rng;
use crate::sensors::Sensors;
use crate::world::{EnvParams, EnvWorld, Push};

struct Env {
    world: EnvWorld,
    sensors: Sensors,
    poses: Vec<Pose3>,
    rng: Rng,
    episode: u64,
}

/// A batch of independent simulated robots.
pub struct BatchSim {
    model: Arc<RobotModel>,
    config: SimConfig,
    envs: Vec<Env>,
    seed: u64,
    scratch_targets: Vec<f32>,
}

impl std::fmt::Debug for BatchSim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchSim")
            .field("model", &self.model.name)
            .field("num_envs", &self.envs.len())
            .field("seed", &self.seed)
            .finish()
    }
}

fn validate(config: &SimConfig) -> Result<(), SimError> {
    if !config.physics_dt_secs.is_finite() || config.physics_dt_secs <= 0.0 {
        return Err(SimError::Config {
            field: "physics_dt_secs",
            message: format!(
                "expected a positive time step, got {}",
                config.physics_dt_secs
            ),
        });
    }
    if config.decimation == 0 {
        return Err(SimError::Config {
            field: "decimation",
            message: "expected at least 1 physics step per control step".into(),
        });
    }
    let r = &config.randomization;
    for (field, range) in [
        ("randomization.friction", r.friction),
        ("randomization.link_mass_scale", r.link_mass_scale),
        ("randomization.kp_scale", r.kp_scale),
        ("randomization.kd_scale", r.kd_scale),
        ("pushes.interval_secs", config.pushes.interval_secs),
        ("reset.base_z_m", config.reset.base_z_m),
    ] {
        if range[0].is_nan() || range[1].is_nan() || range[0] > range[1] {
            return Err(SimError::Config {
                field,
                message: format!("expected [lo, hi] with lo <= hi, got {range:?}"),
            });
        }
    }
    if !(config.pushes.scale.is_finite() && config.pushes.scale >= 0.0) {
        return Err(SimError::Config {
            field: "pushes.scale",
            message: format!("expected a finite number >= 0, got {}", config.pushes.scale),
        });
    }
    if config.pushes.enabled
        && (config.pushes.interval_secs[0].is_nan() || config.pushes.interval_secs[0] <= 0.0)
    {
        return Err(SimError::Config {
            field: "pushes.interval_secs",
            message: "expected a positive lower bound".into(),
        });
    }
    Ok(())
}

impl BatchSim {
    /// Builds `num_envs` worlds, each reset once from its own RNG (`seed`, env index).
    pub fn new(
        model: Arc<RobotModel>,
        config: SimConfig,
        num_envs: usize,
        seed: u64,
    ) -> Result<Self, SimError> {
        validate(&config)?;
        let envs: Result<Vec<Env>, SimError> = (0..num_envs)
            .into_par_iter()
            .map(|i| {
                let mut rng = Rng::for_env(seed, i);
                let world = build_world(&model, &config, &mut rng)?;
                let mut env = Env {
                    world,
                    sensors: Sensors::default(),
                    poses: Vec::new(),
                    rng,
                    episode: 0,
                };
                env.world.sensors(&model, &config, &mut env.sensors);
                env.world.body_poses(&mut env.poses);
                Ok(env)
            })
            .collect();
        Ok(Self {
            model,
            config,
            envs: envs?,
            seed,
            scratch_targets: Vec::new(),
        })
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Number of joints per env (action dimension).
    pub fn num_joints(&self) -> usize {
        self.model.joints.len()
    }

    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Control period = physics dt × decimation, s.
    pub fn control_dt_secs(&self) -> f32 {
        self.config.physics_dt_secs * self.config.decimation as f32
    }

    /// Physics time step, s.
    pub fn physics_dt_secs(&self) -> f32 {
        self.config.physics_dt_secs
    }

    /// One control step for every env: `joint_targets_rad` is env-major
    /// (`num_envs × num_joints`), tracked by PD for `decimation` physics steps.
    pub fn step(&mut self, joint_targets_rad: &[f32]) -> Result<(), SimError> {
        let nj = self.model.joints.len();
        let expected = nj * self.envs.len();
        if joint_targets_rad.len() != expected {
            return Err(SimError::BadLength {
                what: "joint_targets_rad",
                expected,
                got: joint_targets_rad.len(),
            });
        }
        let model = &self.model;
        let config = &self.config;
        self.envs.par_iter_mut().enumerate().for_each(|(i, env)| {
            let targets = joint_targets_rad.get(i * nj..(i + 1) * nj).unwrap_or(&[]);
            env.world.step(config, targets);
            env.world.sensors(model, config, &mut env.sensors);
            env.world.body_poses(&mut env.poses);
        });
        Ok(())
    }

    /// One control step from normalised actions: `q* = q_default + action_scale · a`.
    pub fn step_actions(&mut self, actions: &[f32]) -> Result<(), SimError> {
        let nj = self.model.joints.len();
        let expected = nj * self.envs.len();
        if actions.len() != expected {
            return Err(SimError::BadLength {
                what: "actions",
                expected,
                got: actions.len(),
            });
        }
        let mut targets = std::mem::take(&mut self.scratch_targets);
        targets.resize(expected, 0.0);
        if nj > 0 {
            for (out, a) in targets.chunks_mut(nj).zip(actions.chunks(nj)) {
                self.model
                    .targets_from_actions(a, self.config.action_scale, out);
            }
        }
        let r = self.step(&targets);
        self.scratch_targets = targets;
        r
    }

    /// Rebuilds the listed envs: new randomisation and reset pose from each env's RNG, time 0,
    /// pending pushes cleared.
    pub fn reset_envs(&mut self, env_ids: &[usize]) -> Result<(), SimError> {
        let n = self.envs.len();
        let mut mask = vec![false; n];
        for &e in env_ids {
            *mask.get_mut(e).ok_or(SimError::BadEnv {
                env: e,
                num_envs: n,
            })? = true;
        }
        self.reset_mask(&mask)
    }

    /// Rebuilds every env whose mask entry is true (mask length = `num_envs`).
    pub fn reset_mask(&mut self, mask: &[bool]) -> Result<(), SimError> {
        if mask.len() != self.envs.len() {
            return Err(SimError::BadLength {
                what: "reset mask",
                expected: self.envs.len(),
                got: mask.len(),
            });
        }
        let model = &self.model;
        let config = &self.config;
        self.envs
            .par_iter_mut()
            .zip(mask.par_iter())
            .filter(|(_, m)| **m)
            .try_for_each(|(env, _)| {
                env.world = build_world(model, config, &mut env.rng)?;
                env.episode += 1;
                env.world.sensors(model, config, &mut env.sensors);
                env.world.body_poses(&mut env.poses);
                Ok(())
            })
    }

    /// Sets the multiplier on every later random push (`PushConfig::scale`) in all envs: the
    /// hook of a push curriculum. Errors (and changes nothing) unless `scale` is finite and ≥ 0.
    pub fn set_push_scale(&mut self, scale: f32) -> Result<(), SimError> {
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(SimError::Config {
                field: "pushes.scale",
                message: format!("expected a finite number >= 0, got {scale}"),
            });
        }
        self.config.pushes.scale = scale;
        Ok(())
    }

    /// Starts a push on env `env` at the next control step.
    pub fn push(&mut self, env: usize, push: Push) -> Result<(), SimError> {
        let n = self.envs.len();
        let e = self
            .envs
            .get_mut(env)
            .ok_or(SimError::BadEnv { env, num_envs: n })?;
        e.world.start_push(push);
        Ok(())
    }

    /// Schedules a push on env `env` at simulated time `at_secs` (since its last reset); it
    /// starts with the control step whose start is nearest that time.
    pub fn schedule_push(&mut self, env: usize, at_secs: f32, push: Push) -> Result<(), SimError> {
        let n = self.envs.len();
        let e = self
            .envs
            .get_mut(env)
            .ok_or(SimError::BadEnv { env, num_envs: n })?;
        e.world.scheduled.push((at_secs, push));
        Ok(())
    }

    /// Sensors of one env (after the last step or reset).
    pub fn sensors(&self, env: usize) -> Option<&Sensors> {
        self.envs.get(env).map(|e| &e.sensors)
    }

    /// Sensors of all envs, in env order.
    pub fn all_sensors(&self) -> impl Iterator<Item = &Sensors> {
        self.envs.iter().map(|e| &e.sensors)
    }

    /// World-from-body poses of one env, in `model().bodies` order (for rendering).
    pub fn body_poses(&self, env: usize) -> Option<&[Pose3]> {
        self.envs.get(env).map(|e| e.poses.as_slice())
    }

    /// How many times env `env` has been reset since construction.
    pub fn episode_count(&self, env: usize) -> Option<u64> {
        self.envs.get(env).map(|e| e.episode)
    }

    /// The effective PD gains of one env (after randomisation), in joint order.
    pub fn env_gains(&self, env: usize) -> Option<&[crate::model::PdGains]> {
        self.envs.get(env).map(|e| e.world.env.gains.as_slice())
    }
}

fn build_world(
    model: &RobotModel,
    config: &SimConfig,
    rng: &mut Rng,
) -> Result<EnvWorld, SimError> {
    let params = EnvParams::sample(model, config, rng);
    let world_rng = Rng::new(rng.next_u64());
    EnvWorld::build(model, config, params, world_rng)
}
