//! [`ManagerEnv`]: the manager-based robot environment (mjlab semantics) on
//! `mpcrl-sim::BatchSim` and the MPC command term, implementing the learner's
//! [`VecEnv`] contract.
//!
//! Per policy step (mjlab `ManagerBasedRlEnv.step`, spec §3.3):
//! 1. action → joint targets q* = q⁰ + scale·a, `decimation` physics steps (in the sim);
//! 2. read sensors into [`RobotFrame`]s, update foot histories;
//! 3. terminations (time-out = truncation; tilt, illegal contact, non-finite = terminal);
//! 4. rewards (value × weight × dt, raw values kept in the term table);
//! 5. resets of the done envs (sim, command, clock, plans, buffers);
//! 6. command update: resampling, heading control, gait clock, **MPC solve** every
//!    `run_every_n_steps`;
//! 7. curriculum, observations.
//!
//! Interval pushes and reset/startup randomisation run inside the simulator
//! (`SimConfig::pushes`, `::reset`, `::randomization`), configured from `env.events`.
use std::sync::Arc;

use mpcrl_mpc::{CentroidalInput, HandInput};
use mpcrl_sim::{BatchSim, JointRepresentation, RandomPush, RobotModel, Sensors, SimConfig};

use super::commands::VelocityCommandTerm;
use super::config::{GaitFeedforwardConfig, RobotKind, TaskConfig, TerminationTerm};
use super::error::EnvError;
use super::gait::{GaitClock, LEFT, RIGHT, command_speed};
use super::math::{quat_rotate_inv, yaw_of};
use super::mirror;
use super::mpc_term::MpcCommandTerm;
use super::observations::{ObsGroup, ObsInputs};
use super::plan::{Landmarks, PlanHistory};
use super::rewards::{RewardContext, RewardManager, TermTable};
use super::rng::EnvRng;
use super::state::{FootHistory, FootState, JointInfo, RobotFrame};
use crate::rl::symmetry::Symmetry;
use crate::rl::vec_env::{EnvSpec, StepResult, VecEnv};

/// What a per-step hook sees (for recordings and viewers; `learn` knows no recorder).
#[derive(Debug)]
pub struct StepView<'a> {
    /// Policy steps since construction (global).
    pub global_step: u64,
    /// Seconds per policy step.
    pub step_dt_secs: f32,
    /// The simulator (body poses via `sim.body_poses(env)`, sensors via `sim.sensors(env)`).
    pub sim: &'a BatchSim,
    /// Reward term names, weights and raw per-env values of this step.
    pub terms: &'a TermTable,
    /// `[num_envs]` step rewards.
    pub rewards: &'a [f32],
    /// Envs reset at this step (after their terminal frame).
    pub reset_envs: &'a [usize],
    /// True when the MPC solved at this step.
    pub mpc_solved: bool,
    /// Per env plan histories (None without MPC).
    pub plans: Option<&'a [PlanHistory]>,
    /// The planner's raw plans of its last solve, one per env, with solve status, iterations
    /// and residual (None without MPC).
    pub mpc_plans: Option<&'a [mpcrl_mpc::CentroidalPlan]>,
    /// `[num_envs]` body-frame commands.
    pub commands: &'a [[f32; 3]],
}

/// Receives every step (called at the end of [`VecEnv::step`]).
pub trait StepHook: Send {
    /// Called once per policy step.
    fn post_step(&mut self, view: &StepView<'_>);
    /// Called after `reset_all` has initialised every env (global step 0, before the first
    /// `step`): the view holds the initial state and, with the MPC on, the plans solved at
    /// initialisation, which time-aligned landmarks use for the first 0.7 s. No step happened,
    /// so `rewards` and the term table hold zeros. Default: nothing.
    fn post_reset_all(&mut self, view: &StepView<'_>) {
        let _ = view;
    }
}

/// Counters drained into the log.
#[derive(Debug, Clone, Default)]
struct LogAcc {
    terminations: Vec<u64>,
    episodes: u64,
    lin_track: f64,
    ang_track: f64,
    track_steps: u64,
}

/// The manager-based environment.
pub struct ManagerEnv {
    cfg: TaskConfig,
    model: Arc<RobotModel>,
    sim_cfg: SimConfig,
    sim: BatchSim,
    spec: EnvSpec,
    joints: JointInfo,
    foot_sensor_index: [usize; 2],
    illegal_bodies: Vec<usize>,
    frames: Vec<RobotFrame>,
    foot_hist: Vec<[FootHistory; 2]>,
    prev_ang_mom: Vec<[f32; 3]>,
    commands: VelocityCommandTerm,
    gait: GaitClock,
    rewards: RewardManager,
    mpc: Option<MpcCommandTerm>,
    no_mpc_landmarks: Landmarks,
    actor: ObsGroup,
    critic: ObsGroup,
    noise_rngs: Vec<EnvRng>,
    actions: Vec<f32>,
    prev_actions: Vec<f32>,
    /// `actions.joint_pos.gait_feedforward`, resolved per joint, and the buffer of policy
    /// action + feedforward / scale that the simulator gets.
    feedforward: Option<Feedforward>,
    sim_actions: Vec<f32>,
    episode_steps: Vec<u32>,
    reward_buf: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    reset_ids: Vec<usize>,
    inputs: Vec<CentroidalInput>,
    env_times: Vec<f64>,
    global_step: u64,
    mpc_solved_last: bool,
    log: LogAcc,
    hooks: Vec<Box<dyn StepHook>>,
    seed: u64,
    ground_z_m: f32,
}

impl std::fmt::Debug for ManagerEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ManagerEnv")
            .field("task", &self.cfg.task)
            .field("num_envs", &self.spec.num_envs)
            .field("global_step", &self.global_step)
            .finish()
    }
}

/// The robot model of a config.
pub fn robot_model(robot: RobotKind) -> Result<RobotModel, EnvError> {
    let r = match robot {
        RobotKind::Biped => mpcrl_sim::robots::biped(),
        RobotKind::Themis => mpcrl_sim::robots::themis(),
    };
    r.map_err(|e| EnvError::Sim(e.to_string()))
}

/// The simulator configuration implied by a task config (events → sim randomisation).
pub fn sim_config(cfg: &TaskConfig) -> SimConfig {
    let e = &cfg.env;
    let ev = &e.events;
    let base = match e.scene.joint_representation {
        JointRepresentation::Multibody => SimConfig::default(),
        JointRepresentation::Impulse => SimConfig::default().impulse_joints(),
    };
    let mut s = SimConfig {
        physics_dt_secs: e.scene.physics_dt_secs,
        decimation: e.decimation,
        action_scale: e.actions.joint_pos.scale,
        ..base
    };
    s.randomization.enabled = ev.startup.enabled;
    s.randomization.friction = ev.startup.foot_friction_range;
    s.randomization.link_mass_scale = ev.startup.mass_scale_range;
    s.randomization.base_com_offset_m = [
        ev.startup.base_com_offset_xy_m,
        ev.startup.base_com_offset_xy_m,
        ev.startup.base_com_offset_z_m,
    ];
    s.randomization.kp_scale = ev.startup.pd_gain_scale_range;
    s.randomization.kd_scale = ev.startup.pd_gain_scale_range;
    s.pushes.enabled = ev.push_robot.enabled;
    s.pushes.interval_secs = ev.push_robot.interval_range_secs;
    s.pushes.mode = RandomPush::Velocity {
        max_linvel_mps: [
            ev.push_robot.lin_vel_xy_m_s,
            ev.push_robot.lin_vel_xy_m_s,
            ev.push_robot.lin_vel_z_m_s,
        ],
        max_angvel_radps: [
            ev.push_robot.ang_vel_rp_rad_s,
            ev.push_robot.ang_vel_rp_rad_s,
            ev.push_robot.ang_vel_yaw_rad_s,
        ],
    };
    s.reset.base_xy_m = ev.reset_base.xy_half_range_m;
    s.reset.base_z_m = ev.reset_base.z_offset_range_m;
    s.reset.yaw_rad = ev.reset_base.yaw_half_range_rad;
    s
}

/// The gait feedforward of one robot: per joint, the side whose swing bump moves it and its
/// mid-swing offset in action units (offset / action scale).
struct Feedforward {
    per_joint: Vec<Option<(usize, f32)>>,
    offsets: [f32; 2],
    command_threshold: f32,
}

impl Feedforward {
    fn new(cfg: &GaitFeedforwardConfig, model: &RobotModel, action_scale: f32) -> Self {
        let per_joint = model
            .joints
            .iter()
            .map(|j| {
                super::rewards::swing_pattern(
                    &cfg.swing_offsets_rad,
                    &cfg.side_suffixes,
                    Some(&j.name),
                )
                .map(|(side, offset)| (side, offset / action_scale))
            })
            .collect();
        Self {
            per_joint,
            offsets: cfg.offsets,
            command_threshold: cfg.command_threshold,
        }
    }

    /// `dst = src + ff(φ)` for one env (`src` is the clipped policy action).
    fn add(&self, phase_rad: f32, moving: bool, src: &[f32], dst: &mut [f32]) {
        let bumps = super::rewards::swing_bumps(phase_rad, self.offsets, moving);
        for ((d, s), pj) in dst.iter_mut().zip(src).zip(&self.per_joint) {
            *d = *s
                + pj.map_or(0.0, |(side, off)| {
                    off * bumps.get(side).copied().unwrap_or(0.0)
                });
        }
    }
}

fn foot_index(model: &RobotModel, side: &str) -> Option<usize> {
    model.foot_sites.iter().position(|&site| {
        model
            .sites
            .get(site)
            .map(|s| s.name.to_ascii_lowercase().contains(side))
            .unwrap_or(false)
    })
}

fn frame_from_sensors(
    s: &Sensors,
    foot_idx: [usize; 2],
    illegal: &[usize],
    prev: &RobotFrame,
    dt: f32,
    first: bool,
) -> RobotFrame {
    let mass = if s.total_mass_kg > 0.0 {
        s.total_mass_kg
    } else {
        1.0
    };
    let mut feet = [FootState::default(); 2];
    for (slot, &i) in feet.iter_mut().zip(foot_idx.iter()) {
        if let Some(f) = s.feet.get(i) {
            slot.pos_m = f.pos_world_m;
            slot.quat_xyzw = f.quat_world_xyzw;
            slot.in_contact = f.in_contact;
            slot.force_n = f.contact_force_world_n;
        }
    }
    for (foot, slot) in feet.iter_mut().enumerate() {
        slot.vel_m_s = if first {
            [0.0; 3]
        } else {
            let p = prev.feet.get(foot).map(|f| f.pos_m).unwrap_or(slot.pos_m);
            [
                (slot.pos_m[0] - p[0]) / dt,
                (slot.pos_m[1] - p[1]) / dt,
                (slot.pos_m[2] - p[2]) / dt,
            ]
        };
    }
    let lm = s.linear_momentum_world_kgmps;
    RobotFrame {
        base_pos_m: s.base_pos_world_m,
        base_quat_xyzw: s.base_quat_world_xyzw,
        base_lin_vel_world_m_s: s.base_linvel_world_mps,
        base_ang_vel_world_rad_s: s.base_angvel_world_radps,
        com_m: s.com_world_m,
        com_vel_m_s: [lm[0] / mass, lm[1] / mass, lm[2] / mass],
        ang_mom_kgm2_s: s.angular_momentum_com_world_kgm2ps,
        joint_pos_rad: s.joint_pos_rad.clone(),
        joint_vel_rad_s: s.joint_vel_radps.clone(),
        feet,
        illegal_contact: illegal
            .iter()
            .any(|&b| s.body_ground_contact.get(b).copied().unwrap_or(false)),
    }
}

impl ManagerEnv {
    /// Builds the env of a validated config, seeded with `cfg.agent.seed`.
    pub fn new(cfg: &TaskConfig) -> Result<Self, EnvError> {
        cfg.validate()?;
        let model = Arc::new(robot_model(cfg.env.scene.robot)?);
        let ff_cfg = &cfg.env.actions.joint_pos.gait_feedforward;
        let feedforward = ff_cfg
            .enabled
            .then(|| Feedforward::new(ff_cfg, &model, cfg.env.actions.joint_pos.scale));
        let robot = cfg.env.scene.robot.name();
        let missing = |term: &str, needs: &str| EnvError::MissingRobotPart {
            task: cfg.task.clone(),
            term: term.to_string(),
            needs: needs.to_string(),
            robot: robot.to_string(),
        };
        let left = foot_index(&model, "left")
            .ok_or_else(|| missing("env.scene.robot", "a foot site named *left*"))?;
        let right = foot_index(&model, "right")
            .ok_or_else(|| missing("env.scene.robot", "a foot site named *right*"))?;
        let mut illegal_bodies = Vec::new();
        for (name, term) in cfg.env.terminations.iter() {
            if let TerminationTerm::IllegalContact { bodies } = term {
                let pats: Vec<String> = bodies.iter().map(|b| b.to_ascii_lowercase()).collect();
                let found: Vec<usize> = model
                    .bodies
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| pats.iter().any(|p| b.name.to_ascii_lowercase().contains(p)))
                    .map(|(i, _)| i)
                    .collect();
                if found.is_empty() {
                    return Err(missing(
                        &format!("env.terminations.{name}.bodies"),
                        &format!("a body matching one of {bodies:?}"),
                    ));
                }
                illegal_bodies.extend(found);
            }
        }
        let joints = JointInfo {
            names: model.joints.iter().map(|j| j.name.clone()).collect(),
            default_pos_rad: model.joints.iter().map(|j| j.default_pos_rad).collect(),
            limits_rad: model.joints.iter().map(|j| j.range_rad).collect(),
        };
        let nj = joints.names.len();
        let n = cfg.env.scene.num_envs;
        let sim_cfg = sim_config(cfg);
        let seed = cfg.agent.seed;
        let sim = BatchSim::new(model.clone(), sim_cfg.clone(), n, seed)
            .map_err(|e| EnvError::Sim(e.to_string()))?;
        let step_dt = cfg.env.step_dt_secs();
        let mut mpc_cfg = cfg.env.mpc.clone();
        if mpc_cfg.sync_to_robot {
            mpc_cfg.params.mass_kg = model.total_mass_kg() as f64;
            if let Some(s) = sim.sensors(0) {
                mpc_cfg.params.nominal_com_height_m = s.com_world_m[2] as f64;
            }
        }
        let mpc = if cfg.env.mpc.enabled {
            Some(MpcCommandTerm::new(&mpc_cfg, n, step_dt)?)
        } else {
            None
        };
        let actor = ObsGroup::new("actor", &cfg.env.observations.actor, nj, n);
        let critic = ObsGroup::new("critic", &cfg.env.observations.critic, nj, n);
        let spec = EnvSpec {
            num_envs: n,
            action_dim: nj,
            obs_groups: vec![actor.spec.clone(), critic.spec.clone()],
            step_dt_secs: step_dt,
            max_episode_steps: cfg.env.max_episode_steps(),
        };
        let mut env = Self {
            model,
            sim_cfg,
            sim,
            spec,
            joints,
            foot_sensor_index: [left, right],
            illegal_bodies,
            frames: vec![RobotFrame::default(); n],
            foot_hist: vec![[FootHistory::default(); 2]; n],
            prev_ang_mom: vec![[0.0; 3]; n],
            commands: VelocityCommandTerm::new(&cfg.env.commands.twist, n, seed),
            gait: GaitClock::new(n),
            rewards: RewardManager::new(&cfg.env.rewards, n),
            no_mpc_landmarks: Landmarks {
                fractions: cfg.env.mpc.landmark_fractions.clone(),
                alphas: cfg.env.mpc.landmark_alphas.clone(),
            },
            mpc,
            actor,
            critic,
            noise_rngs: (0..n).map(|i| EnvRng::new(seed, i as u64, 0x0B5)).collect(),
            actions: vec![0.0; n * nj],
            prev_actions: vec![0.0; n * nj],
            feedforward,
            sim_actions: vec![0.0; n * nj],
            episode_steps: vec![0; n],
            reward_buf: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            reset_ids: Vec::new(),
            inputs: Vec::with_capacity(n),
            env_times: vec![0.0; n],
            global_step: 0,
            mpc_solved_last: false,
            log: LogAcc {
                terminations: vec![0; cfg.env.terminations.len()],
                ..LogAcc::default()
            },
            hooks: Vec::new(),
            seed,
            ground_z_m: 0.0,
            cfg: cfg.clone(),
        };
        env.initialise_all();
        Ok(env)
    }

    /// The resolved config.
    pub fn config(&self) -> &TaskConfig {
        &self.cfg
    }
    /// The simulator.
    pub fn sim(&self) -> &BatchSim {
        &self.sim
    }
    /// The robot model.
    pub fn model(&self) -> &Arc<RobotModel> {
        &self.model
    }
    /// Reward term names, weights and the raw per-env values of the last step.
    pub fn reward_terms(&self) -> &TermTable {
        self.rewards.table()
    }
    /// Changes a reward weight while running (applies from the next step).
    pub fn set_reward_weight(&mut self, name: &str, weight: f32) -> bool {
        self.rewards.set_weight(name, weight)
    }
    /// The MPC command term, if the task has one.
    pub fn mpc(&self) -> Option<&MpcCommandTerm> {
        self.mpc.as_ref()
    }
    /// The velocity command term (play/eval pin commands through it).
    pub fn commands_mut(&mut self) -> &mut VelocityCommandTerm {
        &mut self.commands
    }
    /// Current body-frame commands.
    pub fn commands(&self) -> &[[f32; 3]] {
        self.commands.commands()
    }
    /// Env `env`'s robot state after the last step.
    pub fn frame(&self, env: usize) -> Option<&RobotFrame> {
        self.frames.get(env)
    }
    /// Policy steps since the episode of env `env` began.
    pub fn episode_step(&self, env: usize) -> u32 {
        self.episode_steps.get(env).copied().unwrap_or(0)
    }
    /// Global policy steps.
    pub fn global_step(&self) -> u64 {
        self.global_step
    }

    /// Sets the global policy-step count that the curricula read (a resumed run continues
    /// its checkpoint's count); takes effect at the next step.
    pub fn set_global_step(&mut self, step: u64) {
        self.global_step = step;
    }
    /// Adds a per-step hook (recordings, viewers).
    pub fn add_hook(&mut self, hook: Box<dyn StepHook>) {
        self.hooks.push(hook);
    }
    /// Applies a push to env `env` now (eval protocols).
    pub fn push(&mut self, env: usize, push: mpcrl_sim::Push) -> Result<(), EnvError> {
        self.sim
            .push(env, push)
            .map_err(|e| EnvError::Sim(e.to_string()))
    }

    fn read_frame(&mut self, env: usize, first: bool) {
        let Some(s) = self.sim.sensors(env) else {
            return;
        };
        let dt = self.spec.step_dt_secs.max(1e-6);
        let Some(prev) = self.frames.get(env) else {
            return;
        };
        let f = frame_from_sensors(
            s,
            self.foot_sensor_index,
            &self.illegal_bodies,
            prev,
            dt,
            first,
        );
        if let Some(slot) = self.frames.get_mut(env) {
            *slot = f;
        }
    }

    /// Per-env state after a (re)build: clock, command, plans, buffers, frame.
    fn reset_env_state(&mut self, env: usize) {
        self.read_frame(env, true);
        if let Some(h) = self.foot_hist.get_mut(env) {
            h.iter_mut().for_each(FootHistory::reset);
        }
        if let (Some(k), Some(f)) = (self.prev_ang_mom.get_mut(env), self.frames.get(env)) {
            *k = f.ang_mom_kgm2_s;
        }
        self.gait.reset(env);
        self.commands.resample(env);
        if let Some(m) = self.mpc.as_mut() {
            m.reset_env(env);
        }
        let nj = self.spec.action_dim;
        for buf in [&mut self.actions, &mut self.prev_actions] {
            if let Some(a) = buf.get_mut(env * nj..(env + 1) * nj) {
                a.iter_mut().for_each(|v| *v = 0.0);
            }
        }
        if let Some(s) = self.episode_steps.get_mut(env) {
            *s = 0;
        }
        if let Some(t) = self.env_times.get_mut(env) {
            *t = 0.0;
        }
    }

    fn initialise_all(&mut self) {
        for env in 0..self.spec.num_envs {
            self.reset_env_state(env);
        }
        self.global_step = 0;
        self.reset_ids.clear();
        self.reward_buf.fill(0.0);
        if let Some(m) = self.mpc.as_mut() {
            let _ = m.drain_stats();
        }
        self.command_and_mpc_update();
        self.compute_observations();
        self.run_hooks(|h, view| h.post_reset_all(view));
    }

    /// Runs `f` on every hook with a view of the current state.
    fn run_hooks(&mut self, f: impl Fn(&mut Box<dyn StepHook>, &StepView<'_>)) {
        if self.hooks.is_empty() {
            return;
        }
        let mut hooks = std::mem::take(&mut self.hooks);
        let view = StepView {
            global_step: self.global_step,
            step_dt_secs: self.spec.step_dt_secs,
            sim: &self.sim,
            terms: self.rewards.table(),
            rewards: &self.reward_buf,
            reset_envs: &self.reset_ids,
            mpc_solved: self.mpc_solved_last,
            plans: self.mpc.as_ref().map(|m| m.histories()),
            mpc_plans: self.mpc.as_ref().map(|m| m.last_plans()),
            commands: self.commands.commands(),
        };
        for h in hooks.iter_mut() {
            f(h, &view);
        }
        self.hooks = hooks;
    }

    fn mpc_input(&self, env: usize) -> CentroidalInput {
        let f = self.frames.get(env).cloned().unwrap_or_default();
        let mass = self
            .sim
            .sensors(env)
            .map(|s| s.linear_momentum_world_kgmps)
            .unwrap_or([0.0; 3]);
        let q = |foot: &FootState| {
            let q = foot.quat_xyzw;
            [q[3], q[0], q[1], q[2]]
        };
        CentroidalInput {
            com_world_m: f.com_m,
            lin_mom_world_kgmps: mass,
            ang_mom_world_kgm2ps: f.ang_mom_kgm2_s,
            base_yaw_rad: yaw_of(f.base_quat_xyzw),
            foot_pos_world_m: [f.feet[LEFT].pos_m, f.feet[RIGHT].pos_m],
            foot_quat_world_wxyz: [q(&f.feet[LEFT]), q(&f.feet[RIGHT])],
            command_body: self.commands.command(env),
            gait_phase_rad: self.gait.phase_rad(env),
            hands: [HandInput::default(); 2],
            external_force_world_n: [0.0; 3],
        }
    }

    fn command_and_mpc_update(&mut self) {
        let dt = self.spec.step_dt_secs;
        let yaws: Vec<f32> = self
            .frames
            .iter()
            .map(|f| yaw_of(f.base_quat_xyzw))
            .collect();
        self.commands.step(dt, &yaws);
        for env in 0..self.spec.num_envs {
            let cmd = self.commands.command(env);
            self.gait.step(env, cmd, &self.cfg.env.commands.gait, dt);
        }
        self.mpc_solved_last = false;
        let solve = self.mpc.as_mut().map(|m| m.tick()).unwrap_or(false);
        if solve {
            let inputs: Vec<CentroidalInput> =
                (0..self.spec.num_envs).map(|e| self.mpc_input(e)).collect();
            self.inputs = inputs;
            if let Some(m) = self.mpc.as_mut() {
                m.solve(&self.inputs, &self.env_times);
            }
            self.mpc_solved_last = true;
        }
        // Curricula: the last stage whose start has passed sets the ranges / the push scale.
        let step = self.global_step;
        if let Some(stage) = self
            .cfg
            .env
            .curriculum
            .command_stages
            .iter()
            .rev()
            .find(|s| s.start_step <= step)
        {
            if self.commands.ranges() != &stage.ranges {
                self.commands.set_ranges(stage.ranges.clone());
            }
            let share = stage
                .rel_standing_envs
                .unwrap_or(self.cfg.env.commands.twist.rel_standing_envs);
            if self.commands.rel_standing_envs() != share {
                self.commands.set_rel_standing_envs(share);
            }
        }
        let push_scale = self
            .cfg
            .env
            .curriculum
            .push_stages
            .iter()
            .rev()
            .find(|s| s.start_step <= step)
            .map_or(1.0, |s| s.scale);
        if self.sim.config().pushes.scale != push_scale {
            // The config validation checked every stage's scale (finite, ≥ 0), which is all
            // that `set_push_scale` refuses; a refusal would leave the previous scale.
            let _ = self.sim.set_push_scale(push_scale);
        }
    }

    fn compute_observations(&mut self) {
        let nj = self.spec.action_dim;
        for env in 0..self.spec.num_envs {
            let (Some(frame), Some(feet), Some(rng)) = (
                self.frames.get(env),
                self.foot_hist.get(env),
                self.noise_rngs.get_mut(env),
            ) else {
                continue;
            };
            let t = self.env_times.get(env).copied().unwrap_or(0.0);
            let refs = self.mpc.as_ref().and_then(|m| m.sliding_targets(env, t));
            let x = ObsInputs {
                frame,
                feet,
                joints: &self.joints,
                last_action: self.actions.get(env * nj..(env + 1) * nj).unwrap_or(&[]),
                command: self.commands.command(env),
                phase_rad: self.gait.phase_rad(env),
                mpc_com_ref: refs.map(|r| r.0),
                mpc_k_ref: refs.map(|r| r.1),
                ground_z_m: self.ground_z_m,
            };
            self.actor.compute_env(env, &x, rng);
            self.critic.compute_env(env, &x, rng);
        }
    }

    fn terminate(&mut self, env: usize) -> (bool, bool) {
        let max_steps = self.spec.max_episode_steps;
        let Some(f) = self.frames.get(env) else {
            return (false, false);
        };
        let steps = self.episode_steps.get(env).copied().unwrap_or(0);
        let non_finite = self.sim.sensors(env).map(|s| s.non_finite).unwrap_or(false);
        let mut terminal = non_finite;
        let mut timeout = false;
        for (i, (_, term)) in self.cfg.env.terminations.iter().enumerate() {
            let hit = match term {
                TerminationTerm::TimeOut => {
                    let h = steps >= max_steps;
                    timeout |= h;
                    h
                }
                TerminationTerm::BadOrientation { limit_angle_rad } => {
                    f.tilt_rad() > *limit_angle_rad
                }
                TerminationTerm::IllegalContact { .. } => f.illegal_contact,
                TerminationTerm::BaseHeightBelow { min_height_m } => {
                    f.base_pos_m[2] - self.ground_z_m < *min_height_m
                }
            };
            if hit {
                if let Some(c) = self.log.terminations.get_mut(i) {
                    *c += 1;
                }
                if !matches!(term, TerminationTerm::TimeOut) {
                    terminal = true;
                }
            }
        }
        (terminal, timeout && !terminal)
    }

    /// Tracking metric of one env (spec §4.3), logged as Metrics/track_*.
    fn tracking(&self, env: usize) -> (f32, f32) {
        let (Some(f), cmd) = (self.frames.get(env), self.commands.command(env)) else {
            return (0.0, 0.0);
        };
        let v = quat_rotate_inv(f.base_quat_xyzw, f.base_lin_vel_world_m_s);
        let w = quat_rotate_inv(f.base_quat_xyzw, f.base_ang_vel_world_rad_s);
        let lin = (-((cmd[0] - v[0]).powi(2) + (cmd[1] - v[1]).powi(2) + v[2] * v[2]) / 0.25).exp();
        let ang = (-((cmd[2] - w[2]).powi(2) + w[0] * w[0] + w[1] * w[1]) / 0.5).exp();
        (lin, ang)
    }

    fn step_inner(&mut self, actions: &[f32]) {
        let n = self.spec.num_envs;
        let nj = self.spec.action_dim;
        let clip = self.cfg.env.actions.joint_pos.clip;
        std::mem::swap(&mut self.actions, &mut self.prev_actions);
        for (dst, src) in self
            .actions
            .iter_mut()
            .zip(actions.iter().chain(std::iter::repeat(&0.0)))
        {
            *dst = if src.is_finite() {
                src.clamp(-clip, clip)
            } else {
                0.0
            };
        }
        let sim_actions = match &self.feedforward {
            None => &self.actions,
            Some(ff) => {
                for env in 0..n {
                    let moving = self.command_speed(env) > ff.command_threshold;
                    let phase = self.gait.phase_rad(env);
                    let range = env * nj..(env + 1) * nj;
                    if let (Some(dst), Some(src)) = (
                        self.sim_actions.get_mut(range.clone()),
                        self.actions.get(range),
                    ) {
                        ff.add(phase, moving, src, dst);
                    }
                }
                &self.sim_actions
            }
        };
        if let Err(e) = self.sim.step_actions(sim_actions) {
            tracing::warn!("env: sim step failed: {e}");
        }
        let dt = self.spec.step_dt_secs;
        self.global_step += 1;
        for env in 0..n {
            self.read_frame(env, false);
            if let (Some(h), Some(f)) = (self.foot_hist.get_mut(env), self.frames.get(env)) {
                for (hist, foot) in h.iter_mut().zip(f.feet.iter()) {
                    hist.update(foot, dt, self.ground_z_m);
                }
            }
            if let Some(s) = self.episode_steps.get_mut(env) {
                *s += 1;
            }
            if let Some(t) = self.env_times.get_mut(env) {
                *t += dt as f64;
            }
        }
        // Terminations.
        for env in 0..n {
            let (term, trunc) = self.terminate(env);
            if let Some(t) = self.terminated.get_mut(env) {
                *t = term;
            }
            if let Some(t) = self.truncated.get_mut(env) {
                *t = trunc;
            }
        }
        // Rewards.
        let mode = self.cfg.env.mpc.landmark_mode;
        for env in 0..n {
            let (Some(frame), Some(feet)) = (self.frames.get(env), self.foot_hist.get(env)) else {
                continue;
            };
            let (plans, landmarks, inertia_inv) = match self.mpc.as_ref() {
                Some(m) => (m.history(env), m.landmarks(), m.inertia_inv()),
                None => (
                    None,
                    &self.no_mpc_landmarks,
                    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                ),
            };
            let ctx = RewardContext {
                frame,
                feet,
                joints: &self.joints,
                command: self.commands.command(env),
                phase_rad: self.gait.phase_rad(env),
                action: self.actions.get(env * nj..(env + 1) * nj).unwrap_or(&[]),
                prev_action: self
                    .prev_actions
                    .get(env * nj..(env + 1) * nj)
                    .unwrap_or(&[]),
                prev_ang_mom: self.prev_ang_mom.get(env).copied().unwrap_or([0.0; 3]),
                step_dt_secs: dt,
                t_secs: self.env_times.get(env).copied().unwrap_or(0.0),
                plans,
                mode,
                landmarks,
                inertia_inv,
                ground_z_m: self.ground_z_m,
            };
            let r = self.rewards.compute_env(env, &ctx);
            if let Some(slot) = self.reward_buf.get_mut(env) {
                *slot = r;
            }
        }
        for env in 0..n {
            let (lin, ang) = self.tracking(env);
            self.log.lin_track += lin as f64;
            self.log.ang_track += ang as f64;
            self.log.track_steps += 1;
            if let (Some(k), Some(f)) = (self.prev_ang_mom.get_mut(env), self.frames.get(env)) {
                *k = f.ang_mom_kgm2_s;
            }
        }
        // Resets.
        self.reset_ids.clear();
        for env in 0..n {
            let done = self.terminated.get(env).copied().unwrap_or(false)
                || self.truncated.get(env).copied().unwrap_or(false);
            if done {
                self.reset_ids.push(env);
            }
        }
        if !self.reset_ids.is_empty() {
            let ids = std::mem::take(&mut self.reset_ids);
            for &env in &ids {
                let secs = self.episode_steps.get(env).copied().unwrap_or(0) as f32 * dt;
                self.rewards.end_episode(env, secs);
                self.log.episodes += 1;
            }
            if let Err(e) = self.sim.reset_envs(&ids) {
                tracing::warn!("env: sim reset failed: {e}");
            }
            for &env in &ids {
                self.reset_env_state(env);
            }
            self.reset_ids = ids;
        }
        self.command_and_mpc_update();
        self.compute_observations();
        self.run_hooks(|h, view| h.post_step(view));
    }

    /// Replaces the command sampling ranges (Live; next resample).
    pub fn set_command_ranges(&mut self, ranges: super::config::VelocityRanges) {
        self.cfg.env.commands.twist.ranges = ranges.clone();
        self.commands.set_ranges(ranges);
    }

    /// Switches the landmark matching mode (Live).
    pub fn set_landmark_mode(&mut self, mode: super::config::LandmarkMode) {
        self.cfg.env.mpc.landmark_mode = mode;
    }

    /// Replaces the MPC parameters (Rebuild: the planner is rebuilt in place, plans kept).
    pub fn set_mpc_params(&mut self, params: mpcrl_mpc::CentroidalParams) -> Result<(), EnvError> {
        let Some(m) = self.mpc.as_mut() else {
            return Err(EnvError::Mpc(
                "this task has no MPC (env.mpc.enabled = false)".into(),
            ));
        };
        m.set_params(params.clone())?;
        self.cfg.env.mpc.params = params;
        Ok(())
    }

    /// Switches observation noise of both groups (play/eval switch it off).
    pub fn set_observation_noise(&mut self, on: bool) {
        self.actor.set_noise(on);
        self.critic.set_noise(on);
    }

    /// Gait clock phase φ of env `env` [rad] (what the clock observation shows).
    pub fn gait_phase_rad(&self, env: usize) -> f32 {
        self.gait.phase_rad(env)
    }

    /// Speed measure s_cmd of env `env`'s command.
    pub fn command_speed(&self, env: usize) -> f32 {
        command_speed(self.commands.command(env))
    }
}

impl VecEnv for ManagerEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn symmetry(&self) -> Result<Symmetry, String> {
        let names: Vec<String> = self.model.joints.iter().map(|j| j.name.clone()).collect();
        // Axes in the root frame at zero joint angles (the chain of parent-from-body rotations).
        let root_from_body = |mut b: usize| {
            let mut pose = mpcrl_sim::Pose3::IDENTITY;
            while let Some(body) = self.model.bodies.get(b) {
                let Some(parent) = body.parent else { break };
                pose = body.parent_from_body.compose(&pose);
                b = parent;
            }
            pose
        };
        let axes: Vec<[f32; 3]> = self
            .model
            .joints
            .iter()
            .map(|j| root_from_body(j.body).rotate_vector(j.axis_body))
            .collect();
        let joints = mirror::joint_mirror(&names, &axes)
            .map_err(|e| format!("robot `{}` has no left-right mirror: {e}", self.model.name))?;
        let obs = &self.cfg.env.observations;
        Ok(Symmetry {
            actor_obs: mirror::group_mirror(obs.actor.terms.iter().map(|(_, e)| e.kind), &joints),
            critic_obs: mirror::group_mirror(obs.critic.terms.iter().map(|(_, e)| e.kind), &joints),
            actions: joints,
        })
    }

    fn reset_all(&mut self, seed: u64) {
        let n = self.spec.num_envs;
        match BatchSim::new(self.model.clone(), self.sim_cfg.clone(), n, seed) {
            Ok(sim) => self.sim = sim,
            Err(e) => tracing::warn!("env: rebuild for reset_all failed: {e}"),
        }
        self.seed = seed;
        self.commands = VelocityCommandTerm::new(&self.cfg.env.commands.twist, n, seed);
        self.noise_rngs = (0..n).map(|i| EnvRng::new(seed, i as u64, 0x0B5)).collect();
        self.gait = GaitClock::new(n);
        let weights: Vec<(String, f32)> = {
            let t = self.rewards.table();
            t.names
                .iter()
                .cloned()
                .zip(t.weights.iter().copied())
                .collect()
        };
        self.rewards = RewardManager::new(&self.cfg.env.rewards, n);
        for (name, w) in weights {
            self.rewards.set_weight(&name, w);
        }
        if self.mpc.is_some() {
            let mut mpc_cfg = self.cfg.env.mpc.clone();
            if mpc_cfg.sync_to_robot {
                mpc_cfg.params.mass_kg = self.model.total_mass_kg() as f64;
                if let Some(s) = self.sim.sensors(0) {
                    mpc_cfg.params.nominal_com_height_m = s.com_world_m[2] as f64;
                }
            }
            match MpcCommandTerm::new(&mpc_cfg, n, self.spec.step_dt_secs) {
                Ok(m) => self.mpc = Some(m),
                Err(e) => tracing::warn!("env: mpc rebuild failed: {e}"),
            }
        }
        self.frames = vec![RobotFrame::default(); n];
        self.log = LogAcc {
            terminations: vec![0; self.cfg.env.terminations.len()],
            ..LogAcc::default()
        };
        self.initialise_all();
    }

    fn observations(&self, group: &str) -> Option<&[f32]> {
        match group {
            "actor" => Some(&self.actor.buffer),
            "critic" => Some(&self.critic.buffer),
            _ => None,
        }
    }

    fn step(&mut self, actions: &[f32]) -> StepResult<'_> {
        self.step_inner(actions);
        StepResult {
            rewards: &self.reward_buf,
            terminated: &self.terminated,
            truncated: &self.truncated,
        }
    }

    fn drain_log(&mut self) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        self.rewards.drain_log(&mut out);
        if !self.cfg.env.curriculum.push_stages.is_empty() {
            out.push((
                "Curriculum/push_scale".to_string(),
                f64::from(self.sim.config().pushes.scale),
            ));
        }
        if self.log.episodes > 0 {
            let e = self.log.episodes as f64;
            for ((name, _), c) in self
                .cfg
                .env
                .terminations
                .iter()
                .zip(self.log.terminations.iter_mut())
            {
                out.push((format!("Episode_Termination/{name}"), *c as f64 / e));
                *c = 0;
            }
            self.log.episodes = 0;
        }
        if self.log.track_steps > 0 {
            let s = self.log.track_steps as f64;
            out.push(("Metrics/track_lin_vel".to_string(), self.log.lin_track / s));
            out.push(("Metrics/track_ang_vel".to_string(), self.log.ang_track / s));
            self.log.lin_track = 0.0;
            self.log.ang_track = 0.0;
            self.log.track_steps = 0;
        }
        if let Some(m) = self.mpc.as_mut() {
            let st = m.drain_stats();
            if st.env_plans > 0 {
                let p = st.env_plans as f64;
                out.push(("Mpc/failures".to_string(), st.failures as f64));
                out.push(("Mpc/failure_rate".to_string(), st.failures as f64 / p));
                out.push((
                    "Mpc/max_iterations_rate".to_string(),
                    st.max_iterations as f64 / p,
                ));
                out.push(("Mpc/mean_iterations".to_string(), st.iterations as f64 / p));
                out.push((
                    "Mpc/solve_ms".to_string(),
                    1e3 * st.solve_secs / st.solves.max(1) as f64,
                ));
            }
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }
}
