//! Registered tasks and their presets, and config resolution: preset → optional TOML file →
//! dotted overrides → typed [`TaskConfig`] → [`TaskConfig::validate`].
//!
//! | task | robot | rewards |
//! |---|---|---|
//! | `MPC-Guided-Locomotion-Biped` | biped | §4.1 MPC terms + §4.2 regularisation |
//! | `Locomotion-Biped` | biped | §4.3 velocity tracking + §4.2 regularisation (no MPC) |
//! | `MPC-Guided-Locomotion-Themis` | themis | as the biped MPC task, Themis values |
//! | `Locomotion-Themis` | themis | pure RL |
//!
//! The seed's names (`Mjlab-MPC-Guided-Locomotion-Themis`, …: the same names with an
//! `Mjlab-` prefix) are accepted as aliases.
use super::config::*;
use super::error::ConfigError;
use super::overrides::{apply_overrides, parse_overrides};
use super::term_map::TermMap;

/// The registered task names.
pub const TASKS: &[&str] = &[
    "MPC-Guided-Locomotion-Biped",
    "Locomotion-Biped",
    "MPC-Guided-Locomotion-Themis",
    "Locomotion-Themis",
];

/// The canonical name of `name` (exact, or an alias with the seed's `Mjlab-` prefix;
/// case-insensitive).
pub fn canonical_task_name(name: &str) -> Option<&'static str> {
    let stripped = name.strip_prefix("Mjlab-").unwrap_or(name);
    TASKS
        .iter()
        .copied()
        .find(|t| t.eq_ignore_ascii_case(stripped))
}

fn unknown_task(name: &str) -> ConfigError {
    ConfigError::UnknownTask {
        name: name.to_string(),
        known: TASKS.join(", "),
    }
}

fn entry(weight: f32, term: RewardTerm) -> RewardEntry {
    RewardEntry { weight, term }
}

/// Regularisation shared by pure RL and MPC-RL (spec §4.2). Not included, because the
/// simulator reports no per-body-pair self contacts and the biped has no arms: the six
/// self-collision terms; `cop_forward` is left out because in the released setup it reads
/// disabled geoms and is a constant 1 (spec §4.2 note).
fn regularisation(rewards: &mut TermMap<RewardEntry>) {
    let r = rewards;
    r.insert(
        "upright",
        entry(1.0, RewardTerm::Upright(TrackParams { std_sq: 0.2 })),
    );
    r.insert("pose", entry(1.0, RewardTerm::Pose(PoseParams::default())));
    r.insert(
        "dof_pos_limits",
        entry(-1.0, RewardTerm::DofPosLimits(LimitParams::default())),
    );
    r.insert(
        "action_rate_l2",
        entry(-0.25, RewardTerm::ActionRateL2(NoParams {})),
    );
    r.insert(
        "foot_clearance",
        entry(
            -4.0,
            RewardTerm::FootClearance(FootHeightParams {
                target_height_m: 0.15,
                command_threshold: 0.05,
            }),
        ),
    );
    r.insert(
        "foot_swing_height",
        entry(
            -0.25,
            RewardTerm::FootSwingHeight(FootHeightParams {
                target_height_m: 0.10,
                command_threshold: 0.05,
            }),
        ),
    );
    r.insert(
        "soft_landing",
        entry(-1e-5, RewardTerm::SoftLanding(NoParams {})),
    );
    r.insert(
        "foot_gait",
        entry(1.0, RewardTerm::FootGait(FootGaitParams::default())),
    );
    r.insert(
        "stand_still",
        entry(
            -4.0,
            RewardTerm::StandStill(GatedParams {
                command_threshold: 0.1,
            }),
        ),
    );
    r.insert(
        "foot_flat_orientation",
        entry(
            1.0,
            RewardTerm::FootFlatOrientation(SigmaParams { sigma: 0.15 }),
        ),
    );
    r.insert(
        "feet_too_near",
        entry(
            -0.5,
            RewardTerm::FeetTooNear(DistanceParams {
                min_distance_m: 0.15,
            }),
        ),
    );
}

/// The biped's deviations from the Themis regularisation numbers (README "Design decisions"):
/// the compact biped (base 0.98 m up, 0.8 m legs) needs larger hip/knee/ankle excursions to
/// walk than Themis' σ table allows — a 0.5 m/s gait with ±0.25 rad hip pitch scores pose
/// ≈ exp(−4) with the walking σ of 0.1 rad — and a 0.15 m swing clearance is beyond a gait
/// this small; 0.08 m is about 10 % of the leg length, as 0.15 m is for Themis.
fn biped_regularisation(rewards: &mut TermMap<RewardEntry>) {
    if let Some(RewardEntry {
        term: RewardTerm::Pose(p),
        ..
    }) = rewards.get_mut("pose")
    {
        for (joint, sigma) in [
            ("hip_pitch", [0.025, 0.3, 0.4]),
            ("knee", [0.05, 0.6, 0.8]),
            ("ankle", [0.05, 0.3, 0.4]),
        ] {
            if let Some(s) = p.sigma_rad.get_mut(joint) {
                *s = sigma;
            }
        }
    }
    if let Some(RewardEntry {
        term: RewardTerm::FootClearance(p),
        ..
    }) = rewards.get_mut("foot_clearance")
    {
        p.target_height_m = 0.08;
    }
}

/// The MPC landmark terms (spec §4.1, the released code's weights).
fn mpc_terms(rewards: &mut TermMap<RewardEntry>) {
    let r = rewards;
    r.insert(
        "mpc_com",
        entry(2.0, RewardTerm::MpcCom(LandmarkExpParams { w: 1.0 })),
    );
    r.insert(
        "mpc_lin_vel",
        entry(2.0, RewardTerm::MpcLinVel(LandmarkExpParams { w: 4.0 })),
    );
    r.insert(
        "mpc_ang_vel",
        entry(4.0, RewardTerm::MpcAngVel(LandmarkExpParams { w: 2.0 })),
    );
    r.insert(
        "mpc_ang_mom",
        entry(0.05, RewardTerm::MpcAngMom(MpcAngMomParams::default())),
    );
    r.insert(
        "mpc_foot",
        entry(1.0, RewardTerm::MpcFoot(SigmaParams { sigma: 0.2 })),
    );
    r.insert("mpc_grf", entry(0.002, RewardTerm::MpcGrf(NoParams {})));
}

/// The biped's landmark widths: `mpc_ang_vel` w = 0.5 (σ = 1.41 rad/s instead of 0.71) and
/// `mpc_com` w = 10 m⁻² (σ = 0.32 m instead of 1 m). With the released widths the compact
/// biped's angular-velocity landmark sits near zero under exploration noise and its CoM
/// landmark is ≈ 1 whatever the robot does; on one fixed command these widths learnt a forward
/// gait as fast as pure RL (v_x RMSE 0.308 against 0.502 at 1.64M env steps, README
/// "Measured training runs (session 4)").
fn biped_landmark_widths(rewards: &mut TermMap<RewardEntry>) {
    if let Some(RewardEntry {
        term: RewardTerm::MpcAngVel(p),
        ..
    }) = rewards.get_mut("mpc_ang_vel")
    {
        p.w = 0.5;
    }
    if let Some(RewardEntry {
        term: RewardTerm::MpcCom(p),
        ..
    }) = rewards.get_mut("mpc_com")
    {
        p.w = 10.0;
    }
}

/// The pure-RL baseline terms that MPC-RL replaces (spec §4.3).
fn baseline_terms(rewards: &mut TermMap<RewardEntry>) {
    let r = rewards;
    r.insert(
        "track_linear_velocity",
        entry(2.0, RewardTerm::TrackLinVel(TrackParams { std_sq: 0.25 })),
    );
    r.insert(
        "track_angular_velocity",
        entry(2.0, RewardTerm::TrackAngVel(TrackParams { std_sq: 0.5 })),
    );
    r.insert(
        "angular_momentum",
        entry(-0.02, RewardTerm::AngularMomentum(NoParams {})),
    );
    r.insert(
        "body_ang_vel",
        entry(-0.05, RewardTerm::BodyAngVel(NoParams {})),
    );
    r.insert(
        "foot_slip",
        entry(
            -0.1,
            RewardTerm::FootSlip(GatedParams {
                command_threshold: 0.05,
            }),
        ),
    );
}

fn terminations(robot: RobotKind) -> TermMap<TerminationTerm> {
    let mut t = TermMap::new();
    t.insert("time_out", TerminationTerm::TimeOut);
    t.insert(
        "fell_over",
        TerminationTerm::BadOrientation {
            limit_angle_rad: 70f32.to_radians(),
        },
    );
    let bodies = match robot {
        RobotKind::Biped => vec![
            "pelvis".to_string(),
            "torso".to_string(),
            "base".to_string(),
            "shin".to_string(),
            "tibia".to_string(),
        ],
        RobotKind::Themis => vec!["BASE_LINK".to_string(), "TIBIA".to_string()],
    };
    t.insert(
        "illegal_contact",
        TerminationTerm::IllegalContact { bodies },
    );
    t
}

/// The preset of a registered task (or alias).
pub fn preset(name: &str) -> Result<TaskConfig, ConfigError> {
    let canonical = canonical_task_name(name).ok_or_else(|| unknown_task(name))?;
    let robot = if canonical.ends_with("Biped") {
        RobotKind::Biped
    } else {
        RobotKind::Themis
    };
    let with_mpc = canonical.starts_with("MPC-Guided");
    let mut cfg = TaskConfig {
        task: canonical.to_string(),
        ..TaskConfig::default()
    };
    cfg.env.scene.robot = robot;
    cfg.env.terminations = terminations(robot);
    let mut rewards = TermMap::new();
    if with_mpc {
        mpc_terms(&mut rewards);
    } else {
        baseline_terms(&mut rewards);
    }
    regularisation(&mut rewards);
    cfg.env.rewards = rewards;
    cfg.env.mpc.enabled = with_mpc;
    if !with_mpc {
        // The critic of the pure-RL task has no MPC references.
        cfg.env.observations.critic.terms.remove("mpc_com_ref");
        cfg.env.observations.critic.terms.remove("mpc_k_ref");
    }
    cfg.agent.experiment_name = canonical.to_string();
    match robot {
        RobotKind::Biped => {
            // Sized to learn on a 2-core CPU within an hour (README "Environments": about
            // 8k samples per iteration, 2 minibatches of 4096, a 256-128-64 network, and a
            // wall-clock budget that ends the run with a checkpoint before 60 minutes).
            cfg.env.scene.num_envs = 256;
            cfg.env.mpc.params = mpcrl_mpc::CentroidalParams::compact_biped();
            cfg.env.commands.gait.period_secs = cfg.env.mpc.params.gait_period_secs as f32;
            cfg.agent.num_steps_per_env = 32;
            // 2400 iterations (19.7M env steps): with 100 Hz physics a quiet 2-core box runs
            // 5660 env steps/s (MPC preset) / 6280 (pure RL), so 1200 iterations ended the run
            // after ≈ 29 minutes; now the wall-clock budget below ends it.
            cfg.agent.max_iterations = 2400;
            cfg.agent.save_interval = 100;
            cfg.agent.max_wall_secs = 3300.0;
            cfg.agent.policy.actor_hidden_dims = vec![256, 128, 64];
            cfg.agent.policy.critic_hidden_dims = vec![256, 128, 64];
            // With std 1.0 the biped falls within ~40 steps and the step reward is negative
            // (−0.28 per step against +0.18 standing still, measured over 16 envs × 200
            // steps), so early PPO learns to fall sooner; std 0.3 keeps it positive (+0.06).
            cfg.agent.policy.init_noise_std = 0.3;
            // Action scale 0.25 (spec: 0.5): the exploration noise in joint space is scale × std,
            // and with k_p 400 every 0.02-s step of white target noise jolts the 11-kg trunk.
            // Random actions of std 0.3 over 16 envs × 200 steps: scale 0.5 falls 23 times,
            // rms |ω_xy| 3.7 rad/s, track_angular_velocity ≈ 0.008 (no signal); scale 0.25 falls
            // 3 times, 1.85 rad/s, 0.057. Training at equal env steps: 210- vs 94-step episodes
            // after 90k steps, tracking reward 0.65 vs 0.40 per second after 336k.
            cfg.env.actions.joint_pos.scale = 0.25;
            // desired_kl 0.02 (spec 0.01): the adaptive rule keeps the per-iteration KL at
            // desired_kl, so an ~850-iteration budget moves the policy ~850 × desired_kl; at
            // equal env steps (scale 0.5) 0.02 gave 202- vs 129-step episodes after 582k steps,
            // and with scale 0.25 the same joint-space change costs 4× the KL.
            cfg.agent.algorithm.desired_kl = 0.02;
            // 4 epochs × 2 mini-batches: the spec's 5 × 4 learnt no faster per env step here
            // (equal episode length and tracking reward at 420k steps; the adaptive KL rule
            // just lowers the learning rate to keep the per-iteration KL at desired_kl).
            cfg.agent.algorithm.num_mini_batches = 2;
            cfg.agent.algorithm.num_learning_epochs = 4;
            biped_regularisation(&mut cfg.env.rewards);
            // Physics at 100 Hz (dt 0.01 s, decimation 2: the same 50-Hz policy). The spec's
            // 200 Hz is Themis' GPU setting; on this CPU the biped's env step costs 130–144 µs
            // at 100 Hz against 291–332 µs at 200 Hz, it stands as well (sim test
            // `biped_stands_for_5_s_at_100_hz_physics`) and fell as often under random actions
            // (sim README, "100 Hz physics"); the whole training loop runs 1.35× the env steps
            // per hour (3340 vs 2480 per thread, README "Measured training runs (session 6)").
            cfg.env.scene.physics_dt_secs = 0.01;
            cfg.env.decimation = 2;
            if with_mpc {
                biped_landmark_widths(&mut cfg.env.rewards);
                // Time-aligned landmarks (spec §8.1, the paper's wording; the released code and
                // the Themis presets use plan mode). In plan mode `mpc_com` compares the CoM now
                // with where the latest plan puts it 0.07–0.70 s later, so with w = 10 it pays
                // 0.23 per step more for standing than for walking at 0.49 m/s under a 1 m/s
                // command; time-aligned, it pays 0.59 more for walking (`--example
                // reward_probe`). Training at equal env steps (seed 42, 1 thread): v_x RMSE
                // 0.374 vs 0.443 at 4.1M; the default 55-minute run ends at 0.220 with no falls
                // (README "Measured training runs (session 7)").
                cfg.env.mpc.landmark_mode = LandmarkMode::TimeAligned;
            }
            // Gait feedforward (the phase clock's swing fold added to the joint targets; the
            // policy learns a residual): at equal env steps it tracked better in both measured
            // pairs, v_x RMSE 0.446 vs 0.475 (200 Hz, 6M steps) and 0.432 vs 0.476 (100 Hz,
            // 5.7M), README "Measured training runs (session 6)". Both biped presets use it,
            // so the pure-RL comparison keeps the same action space.
            cfg.env.actions.joint_pos.gait_feedforward.enabled = true;
            // Empirical observation normalisation (spec: off). Un-normalised, the three command
            // inputs sit beside twelve joint velocities of several rad/s with ±1.5 rad/s noise,
            // and the policy ignored them (a fixed-command sweep reached 0.05–0.07 m/s for any
            // v_x command); normalised, v_x RMSE 0.419 at 4.9M env steps against 0.468 and the
            // v_x response 0.13 / 0.17 m/s for commands 0.5 / 1.0 (README, session 6).
            cfg.agent.policy.empirical_normalization = true;
            // Push curriculum: no pushes for the first 6000 policy steps per env (1.5M env
            // steps, about 13 minutes of the default run on 2 cores), half-size pushes until
            // 12000, then the spec's. With full pushes from the start, 95–100 % of the early
            // episodes end in a fall and the mean episode is 7 s of 20; without pushes the
            // episodes reach 19 s by 1.1M env steps (README "Design decisions").
            cfg.env.curriculum.push_stages = vec![
                PushStage {
                    start_step: 0,
                    scale: 0.0,
                },
                PushStage {
                    start_step: 6000,
                    scale: 0.5,
                },
                PushStage {
                    start_step: 12_000,
                    scale: 1.0,
                },
            ];
            // 100 ADMM iterations instead of 200: the landmark rewards of the capped plans are
            // within 0.5 % (mpc_com, mpc_lin_vel, mpc_ang_vel) and 6 % (mpc_ang_mom) of fully
            // converged plans (2000 iterations, eps 1e-5), at about half the solve time (README
            // "Design decisions").
            cfg.env.mpc.params.solver.max_iter = 100;
        }
        RobotKind::Themis => {
            // Spec §5 / §8.3 (the GPU settings of the paper, scaled down in env count).
            cfg.env.scene.num_envs = 512;
            cfg.agent.num_steps_per_env = 24;
            cfg.agent.max_iterations = 15_000;
            cfg.agent.save_interval = 500;
        }
    }
    Ok(cfg)
}

/// Parses a TOML document into a config (unknown keys are errors naming their path).
pub fn from_toml_str(text: &str, source_name: &str) -> Result<TaskConfig, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })
}

/// The config as a TOML document (keys in config order).
pub fn to_toml_string(cfg: &TaskConfig) -> Result<String, ConfigError> {
    toml::to_string(cfg).map_err(|e| ConfigError::Parse {
        source_name: format!("config of {}", cfg.task),
        message: e.to_string(),
    })
}

/// Applies dotted overrides (`--env.scene.num-envs 64` …) to `base`, then validates.
pub fn apply_override_args(base: &TaskConfig, args: &[String]) -> Result<TaskConfig, ConfigError> {
    let overrides = parse_overrides(args)?;
    let mut table = toml::Table::try_from(base).map_err(|e| ConfigError::Parse {
        source_name: format!("preset {}", base.task),
        message: e.to_string(),
    })?;
    apply_overrides(&mut table, &overrides)?;
    let cfg: TaskConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| ConfigError::Parse {
            source_name: "overrides".to_string(),
            message: e.to_string(),
        })?;
    cfg.validate()?;
    Ok(cfg)
}

/// Resolves a task: its preset with the overrides applied, validated.
pub fn resolve(task: &str, override_args: &[String]) -> Result<TaskConfig, ConfigError> {
    apply_override_args(&preset(task)?, override_args)
}

/// Play variant (spec §3.7): no pushes, no observation noise, play command ranges, no
/// curricula (they are training schedules; a command stage would replace the play ranges). The
/// falling terminations (tilt, illegal contact) stay on, so `play` and the evaluation
/// protocols count falls as terminations.
pub fn to_play_mode(cfg: &mut TaskConfig) {
    cfg.env.curriculum.command_stages.clear();
    cfg.env.curriculum.push_stages.clear();
    cfg.env.events.push_robot.enabled = false;
    cfg.env.observations.actor.enable_noise = false;
    cfg.env.observations.critic.enable_noise = false;
    cfg.env.commands.twist.ranges.lin_vel_x_m_s = [-0.75, 1.5];
}
