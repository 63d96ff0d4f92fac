//! [`LearnTaskEnv`]: a registered `mpcrl-learn` task (the real manager-based env with its MPC
//! command term and reward terms) driven by the session, with actions from a trained policy
//! (`--checkpoint`) or zero (the default pose under PD).
//!
//! What the viewer gets: body poses of every env, the reward term table (weights editable live),
//! and for the selected env its newest MPC plan (CoM path, landmarks with their weights and
//! rewards, landing targets, planned vs measured foot forces) and the solver status.
use std::path::Path;
use std::sync::Arc;

use glam::Vec3;
use mpcrl_learn::env::config::{LandmarkMode, TaskConfig};
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::plan::PlanQuantity;
use mpcrl_learn::env::{tasks, train};
use mpcrl_learn::rl::runner::OnPolicyRunner;
use mpcrl_learn::rl::vec_env::VecEnv;
use mpcrl_sim::Push;

use super::SessionError;
use super::env::{SessionEnv, StepInputs};
use super::frame::{BodyVisual, Frame, Landmark, SolverView};
use super::params::{ParamClass, ParamSpec};
use super::sim_env::{to_pose, visuals_of};
use crate::render::Pose;

/// Width of the CoM landmark reward shown in the inspector: the `mpc_com` term's σ = 1 m
/// (w_p = 1, spec §4.1).
const COM_LANDMARK_SIGMA_M: f32 = 1.0;

fn env_err(e: impl std::fmt::Display) -> SessionError {
    SessionError::Env {
        reason: e.to_string(),
    }
}

/// A learn task in the session.
pub struct LearnTaskEnv {
    name: String,
    cfg: TaskConfig,
    env: ManagerEnv,
    policy: Option<OnPolicyRunner>,
    visuals: Arc<Vec<BodyVisual>>,
    visual_body: Vec<usize>,
    term_names: Arc<Vec<String>>,
    /// Last command applied to every env (the session's command velocity).
    applied_command: Option<[f32; 3]>,
    last_error: Option<String>,
}

impl std::fmt::Debug for LearnTaskEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LearnTaskEnv")
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

impl LearnTaskEnv {
    /// Builds `task` (a registered learn task or alias) with `num_envs` envs in play mode (no
    /// random pushes, no observation noise); with a checkpoint, the config saved beside it is
    /// used and its policy acts, otherwise the actions are zero.
    pub fn new(
        task: &str,
        num_envs: u32,
        seed: u64,
        checkpoint: Option<&Path>,
    ) -> Result<Self, SessionError> {
        let overrides = vec!["--env.scene.num-envs".to_string(), num_envs.to_string()];
        let (mut cfg, policy) = match checkpoint {
            Some(ck) => {
                let cfg = train::config_for_checkpoint(task, ck, &overrides).map_err(env_err)?;
                (cfg, Some(train::load_policy(ck).map_err(env_err)?))
            }
            None => (tasks::resolve(task, &overrides).map_err(env_err)?, None),
        };
        // Watching: no random pushes or observation noise (the user pushes), as `mpcrl play`.
        tasks::to_play_mode(&mut cfg);
        let mut env = ManagerEnv::new(&cfg).map_err(env_err)?;
        env.reset_all(seed);
        if let (Some(p), Some(ck)) = (&policy, checkpoint) {
            train::check_policy_fits(&env, p, ck).map_err(env_err)?;
        }
        let (visuals, visual_body) = visuals_of(env.model());
        let term_names = Arc::new(env.reward_terms().names.clone());
        Ok(Self {
            name: cfg.task.clone(),
            cfg,
            env,
            policy,
            visuals: Arc::new(visuals),
            visual_body,
            term_names,
            applied_command: None,
            last_error: None,
        })
    }

    /// Adds a per-step hook to the env (a rerun sink or a recorder watching the session).
    pub fn add_hook(&mut self, hook: Box<dyn mpcrl_learn::env::manager_env::StepHook>) {
        self.env.add_hook(hook);
    }
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from(a)
}

impl SessionEnv for LearnTaskEnv {
    fn name(&self) -> &str {
        &self.name
    }

    fn num_envs(&self) -> u32 {
        u32::try_from(self.env.spec().num_envs).unwrap_or(u32::MAX)
    }

    fn control_dt_secs(&self) -> f64 {
        f64::from(self.env.spec().step_dt_secs)
    }

    fn bodies(&self) -> Arc<Vec<BodyVisual>> {
        Arc::clone(&self.visuals)
    }

    fn term_names(&self) -> Arc<Vec<String>> {
        Arc::clone(&self.term_names)
    }

    fn params(&self) -> Vec<ParamSpec> {
        let mut out = reward_weight_params(&self.env);
        if self.cfg.env.mpc.enabled {
            out.push(ParamSpec {
                path: "env.mpc.params.horizon_steps".into(),
                class: ParamClass::Rebuild,
                min: 2.0,
                max: 50.0,
                unit: "steps".into(),
                integer: true,
                value: f64::from(u32::try_from(self.cfg.env.mpc.params.horizon_steps).unwrap_or(0)),
                doc: "MPC horizon N (re-allocates the planner, keeps env state)".into(),
            });
        }
        out
    }

    fn set_param(&mut self, path: &str, value: f64) -> Result<(), SessionError> {
        set_param_literal(&mut self.env, path, value)?;
        if path == "env.mpc.params.horizon_steps" {
            self.cfg.env.mpc.params.horizon_steps = value.round() as usize;
        }
        Ok(())
    }

    fn reset(&mut self, seed: u64) {
        self.env.reset_all(seed);
        self.applied_command = None;
    }

    fn step(&mut self, inputs: &StepInputs) {
        let n = self.env.spec().num_envs;
        let mass_kg = self.env.model().total_mass_kg().max(1e-3);
        for (env, impulse) in &inputs.impulses_n_s {
            let dv = *impulse / mass_kg;
            let push = Push::Velocity {
                delta_linvel_world_mps: [dv.x, dv.y, dv.z],
                delta_angvel_world_radps: [0.0; 3],
            };
            if let Err(e) = self.env.push(*env as usize, push) {
                self.last_error = Some(e.to_string());
            }
        }
        if self.applied_command != Some(inputs.command_twist) {
            for e in 0..n {
                self.env
                    .commands_mut()
                    .set_fixed(e, Some(inputs.command_twist));
            }
            self.applied_command = Some(inputs.command_twist);
        }
        let actions = match &self.policy {
            Some(p) => {
                let obs = self.env.observations("actor").unwrap_or(&[]).to_vec();
                match p.act_inference(&obs, n) {
                    Ok(a) => a,
                    Err(e) => {
                        self.last_error = Some(e.to_string());
                        vec![0.0; n * self.env.spec().action_dim]
                    }
                }
            }
            None => vec![0.0; n * self.env.spec().action_dim],
        };
        self.env.step(&actions);
    }

    fn write_frame(&self, selected_env: u32, frame: &mut Frame) {
        write_learn_frame(
            &self.env,
            self.cfg.env.mpc.landmark_mode,
            &self.visual_body,
            selected_env,
            frame,
        );
        if frame.last_error.is_none() {
            frame.last_error.clone_from(&self.last_error);
        }
    }
}

/// The live reward weights of a learn env as parameters `env.rewards.<term>.weight` (slider
/// range ±5 × |weight|, at least ±0.1).
pub(crate) fn reward_weight_params(env: &ManagerEnv) -> Vec<ParamSpec> {
    let terms = env.reward_terms();
    terms
        .names
        .iter()
        .zip(&terms.weights)
        .map(|(name, w)| {
            let span = (5.0 * f64::from(w.abs())).max(0.1);
            ParamSpec {
                path: format!("env.rewards.{name}.weight"),
                class: ParamClass::Live,
                min: -span,
                max: span,
                unit: String::new(),
                integer: false,
                value: f64::from(*w),
                doc: format!("weight of the `{name}` reward term (value × weight × dt)"),
            }
        })
        .collect()
}

/// Applies a validated parameter value through `ManagerEnv::apply_edit` and returns the
/// literal it applied (integers for `…horizon_steps`).
pub(crate) fn set_param_literal(
    env: &mut ManagerEnv,
    path: &str,
    value: f64,
) -> Result<String, SessionError> {
    let literal = if path.ends_with("horizon_steps") {
        format!("{}", value.round() as i64)
    } else {
        format!("{value}")
    };
    env.apply_edit(path, &literal).map_err(env_err)?;
    Ok(literal)
}

/// Env time of one env (its episode time, the clock its plans are stamped with).
fn env_time_secs(env: &ManagerEnv, e: usize) -> f64 {
    f64::from(env.episode_step(e)) * f64::from(env.spec().step_dt_secs)
}

/// Per-landmark CoM targets `(α, x̂)` of env `e` at its current time.
fn com_landmarks(env: &ManagerEnv, mode: LandmarkMode, e: usize) -> Vec<(f32, [f32; 3])> {
    let mut out = Vec::new();
    if let (Some(mpc), Some(h)) = (env.mpc(), env.mpc().and_then(|m| m.history(e))) {
        h.landmark_targets(
            mode,
            mpc.landmarks(),
            PlanQuantity::Com,
            env_time_secs(env, e),
            &mut out,
        );
    }
    out
}

/// Writes what viewers show of a learn env into `frame`: body poses of every env (through
/// `visual_body`, the body index of each visual from [`visuals_of`]), the reward term table,
/// per-env CoM landmark rewards and, for `selected_env`, the newest MPC plan and solver status.
/// Used by [`LearnTaskEnv`] and by `mpcrl record --render`.
pub fn write_learn_frame(
    env: &ManagerEnv,
    mode: LandmarkMode,
    visual_body: &[usize],
    selected_env: u32,
    frame: &mut Frame,
) {
    let n = env.spec().num_envs;
    frame.body_poses.clear();
    for e in 0..n {
        let poses = env.sim().body_poses(e).unwrap_or(&[]);
        for &b in visual_body {
            frame
                .body_poses
                .push(poses.get(b).map_or(Pose::IDENTITY, to_pose));
        }
    }
    let terms = env.reward_terms();
    frame.term_weights.clone_from(&terms.weights);
    frame.term_raw.clone_from(&terms.raw);

    // Landmark rewards of every env: exp(−‖c − ĉ_ℓ‖²/σ²) of the CoM landmarks.
    let per_env = env.mpc().map_or(0, |m| m.landmarks().alphas.len());
    frame.landmarks_per_env = u32::try_from(per_env).unwrap_or(0);
    frame.landmark_rewards.clear();
    for e in 0..n {
        let targets = com_landmarks(env, mode, e);
        let com = env.frame(e).map_or([0.0; 3], |f| f.com_m);
        for l in 0..per_env {
            let reward = targets
                .get(l)
                .map_or(0.0, |(_, t)| landmark_reward((v3(com) - v3(*t)).length()));
            frame.landmark_rewards.push(reward);
        }
    }

    let sel = selected_env as usize;
    frame.plan = Default::default();
    frame.solver = None;
    let (Some(mpc), Some(robot)) = (env.mpc(), env.frame(sel)) else {
        return;
    };
    let com = v3(robot.com_m);
    if let Some(plan) = mpc.history(sel).and_then(|h| h.latest()) {
        frame.plan.com_path_m = std::iter::once(com)
            .chain(plan.com_m.iter().map(|c| v3(*c)))
            .collect();
        let stages = mpc.landmarks().stage_positions(plan.horizon());
        for (i, (alpha, target)) in com_landmarks(env, mode, sel).into_iter().enumerate() {
            let error_m = (com - v3(target)).length();
            frame.plan.landmarks.push(Landmark {
                stage: stages.get(i).map_or(0, |s| s.round() as u32 + 1),
                position_m: v3(target),
                weight: alpha,
                error_m,
                reward: landmark_reward(error_m),
            });
        }
        frame.plan.footholds_m = plan
            .landing_targets_m
            .iter()
            .flatten()
            .map(|p| v3(*p))
            .collect();
        let forces = plan.forces_at(env_time_secs(env, sel));
        for (foot, f) in robot.feet.iter().zip(forces) {
            frame.plan.planned_forces_n.push((v3(foot.pos_m), v3(f)));
        }
    }
    for foot in &robot.feet {
        frame
            .plan
            .measured_forces_n
            .push((v3(foot.pos_m), v3(foot.force_n)));
    }
    if let Some(last) = mpc.last_plans().get(sel) {
        frame.solver = Some(SolverView {
            solver: format!(
                "pi^n MPC (batched ADMM, {} envs per solve)",
                env.spec().num_envs
            ),
            status: format!("{:?}", last.status),
            iterations: last.iterations,
            solve_time_secs: mpc.last_solve_secs(),
        });
    }
}

/// The inspector's landmark reward exp(−e²/σ²), σ = [`COM_LANDMARK_SIGMA_M`].
fn landmark_reward(error_m: f32) -> f32 {
    (-(error_m * error_m) / (COM_LANDMARK_SIGMA_M * COM_LANDMARK_SIGMA_M)).exp()
}
