//! Training, playing and evaluating a registered task: the logic behind `mpcrl train`,
//! `play`, `eval` and `export` (the CLI is a thin shell over this module).
//!
//! A training run writes `runs/<experiment>/<YYYY-MM-DD_HH-MM-SS>[_<run_name>]/` with
//! `config.toml` (the resolved config), checkpoints `model_<i>.pt`, `metrics.csv` (one row
//! per iteration) and `curves/<metric>.png`.
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::rl::checkpoint::checkpoint_file_name;
use crate::rl::config::{LrSchedule, PpoConfig};
use crate::rl::nn::Activation;
use crate::rl::runner::{IterationMetrics, OnPolicyRunner};
use crate::rl::vec_env::VecEnv;

use super::config::{TaskConfig, VelocityRanges};
use super::error::EnvError;
use super::manager_env::ManagerEnv;
use super::math::quat_rotate_inv;
use super::png::write_chart;
use super::tasks;

fn io_err(path: &Path, e: std::io::Error) -> EnvError {
    EnvError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn learner<E: std::fmt::Display>(e: E) -> EnvError {
    EnvError::Learner(e.to_string())
}

/// The learner's configuration of a task (`agent.*`).
pub fn to_ppo_config(cfg: &TaskConfig) -> PpoConfig {
    let a = &cfg.agent;
    let mut p = PpoConfig {
        num_steps_per_env: a.num_steps_per_env,
        max_iterations: a.max_iterations,
        save_interval: a.save_interval,
        actor_obs_group: "actor".to_string(),
        critic_obs_group: "critic".to_string(),
        ..PpoConfig::default()
    };
    p.actor.hidden_dims = a.policy.actor_hidden_dims.clone();
    p.actor.activation = Activation::Elu;
    p.actor.obs_normalization = a.policy.empirical_normalization;
    p.actor.init_noise_std = a.policy.init_noise_std;
    p.critic.hidden_dims = a.policy.critic_hidden_dims.clone();
    p.critic.activation = Activation::Elu;
    p.critic.obs_normalization = a.policy.empirical_normalization;
    let al = &a.algorithm;
    let g = &mut p.algorithm;
    g.learning_rate = al.learning_rate;
    g.schedule = if al.schedule == "fixed" {
        LrSchedule::Fixed
    } else {
        LrSchedule::Adaptive
    };
    g.desired_kl = al.desired_kl;
    g.gamma = al.gamma;
    g.lam = al.lam;
    g.clip_param = al.clip_param;
    g.use_clipped_value_loss = al.use_clipped_value_loss;
    g.symmetry = al.symmetry.clone();
    g.value_loss_coef = al.value_loss_coef;
    g.entropy_coef = al.entropy_coef;
    g.max_grad_norm = al.max_grad_norm;
    g.num_learning_epochs = al.num_learning_epochs;
    g.num_mini_batches = al.num_mini_batches;
    p
}

/// UTC `YYYY-MM-DD_HH-MM-SS` of a Unix time.
pub fn utc_stamp(unix_secs: u64) -> String {
    let days = (unix_secs / 86_400) as i64;
    let rem = unix_secs % 86_400;
    // Civil-from-days (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}-{m:02}-{d:02}_{:02}-{:02}-{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

/// The experiment folder name of a config (`agent.experiment_name`, else the task).
pub fn experiment_name(cfg: &TaskConfig) -> String {
    if cfg.agent.experiment_name.is_empty() {
        cfg.task.clone()
    } else {
        cfg.agent.experiment_name.clone()
    }
}

/// The newest run directory (by name) that holds a checkpoint; a run directory made for the
/// current run before the lookup, still empty, is skipped.
fn latest_run_with_checkpoint(exp_dir: &Path) -> Option<PathBuf> {
    let mut runs: Vec<PathBuf> = std::fs::read_dir(exp_dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    runs.sort();
    runs.into_iter()
        .rev()
        .find(|r| latest_checkpoint(r).is_some())
}

/// Checkpoint number of `model_<i>.pt`.
pub fn checkpoint_iteration(path: &Path) -> Option<u32> {
    path.file_name()?
        .to_str()?
        .strip_prefix("model_")?
        .strip_suffix(".pt")?
        .parse()
        .ok()
}

/// The latest `model_<i>.pt` (highest i) in a run directory.
pub fn latest_checkpoint(run_dir: &Path) -> Option<PathBuf> {
    std::fs::read_dir(run_dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter_map(|p| checkpoint_iteration(&p).map(|i| (i, p)))
        .max_by_key(|(i, _)| *i)
        .map(|(_, p)| p)
}

/// The checkpoint a resumed run loads: `runs/<experiment>/<load_run or latest>/<load_checkpoint
/// or latest>`.
pub fn resume_checkpoint(cfg: &TaskConfig, runs_dir: &Path) -> Result<PathBuf, EnvError> {
    let exp_dir = runs_dir.join(experiment_name(cfg));
    let run = if cfg.agent.load_run.is_empty() {
        latest_run_with_checkpoint(&exp_dir).ok_or_else(|| EnvError::Io {
            path: exp_dir.display().to_string(),
            message: "no run with a model_<i>.pt to resume (agent.load_run is empty)".into(),
        })?
    } else {
        let p = Path::new(&cfg.agent.load_run);
        if p.is_absolute() || p.exists() {
            p.to_path_buf()
        } else {
            exp_dir.join(p)
        }
    };
    let ck = if cfg.agent.load_checkpoint.is_empty() {
        latest_checkpoint(&run).ok_or_else(|| EnvError::Io {
            path: run.display().to_string(),
            message: "no model_<i>.pt checkpoint in the run (agent.load_checkpoint is empty)"
                .into(),
        })?
    } else {
        run.join(&cfg.agent.load_checkpoint)
    };
    if !ck.is_file() {
        return Err(EnvError::Io {
            path: ck.display().to_string(),
            message: "checkpoint not found (agent.load_checkpoint)".into(),
        });
    }
    Ok(ck)
}

/// What a progress display needs after each iteration.
#[derive(Debug)]
pub struct IterationReport<'a> {
    /// Iterations completed.
    pub iteration: u32,
    /// The run's iteration target.
    pub max_iterations: u32,
    /// The learner's metrics.
    pub metrics: &'a IterationMetrics,
    /// Wall-clock seconds since the run started.
    pub elapsed_secs: f64,
    /// The run directory.
    pub run_dir: &'a Path,
}

/// The end of a training run.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// The run directory.
    pub run_dir: PathBuf,
    /// Iterations completed (including resumed ones).
    pub iterations: u32,
    /// Env steps collected in total.
    pub total_env_steps: u64,
    /// The last checkpoint written.
    pub last_checkpoint: PathBuf,
    /// True when `agent.max_wall_secs` ended the run.
    pub stopped_by_wall_clock: bool,
    /// The checkpoint the run resumed from, if any.
    pub resumed_from: Option<PathBuf>,
    /// Seconds of wall-clock time.
    pub wall_secs: f64,
}

fn metric_columns(cfg: &TaskConfig) -> Vec<String> {
    let mut c: Vec<String> = cfg
        .env
        .rewards
        .names()
        .map(|n| format!("Episode_Reward/{n}"))
        .collect();
    c.extend(
        cfg.env
            .terminations
            .names()
            .map(|n| format!("Episode_Termination/{n}")),
    );
    c.push("Metrics/track_lin_vel".into());
    c.push("Metrics/track_ang_vel".into());
    if cfg.env.mpc.enabled {
        for n in [
            "failures",
            "failure_rate",
            "max_iterations_rate",
            "mean_iterations",
            "solve_ms",
        ] {
            c.push(format!("Mpc/{n}"));
        }
    }
    if !cfg.env.curriculum.push_stages.is_empty() {
        c.push("Curriculum/push_scale".into());
    }
    c
}

const BASE_COLUMNS: &[&str] = &[
    "iteration",
    "total_env_steps",
    "wall_secs",
    "mean_reward",
    "mean_episode_length",
    "mean_step_reward",
    "value_loss",
    "surrogate_loss",
    "entropy",
    "kl",
    "learning_rate",
    "action_std",
    "steps_per_sec",
    "collection_secs",
    "learn_secs",
];

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

fn csv_row(m: &IterationMetrics, wall: f64, extra: &[String]) -> String {
    let u = &m.update;
    let mut row = format!(
        "{},{},{:.3},{},{},{},{},{},{},{},{},{},{:.1},{:.4},{:.4}",
        m.iteration,
        m.total_env_steps,
        wall,
        opt(m.mean_episode_reward),
        opt(m.mean_episode_length),
        m.mean_step_reward,
        u.value_loss,
        u.surrogate_loss,
        u.entropy,
        u.kl,
        u.learning_rate,
        m.mean_action_std,
        m.steps_per_sec,
        m.collection_secs,
        m.learn_secs
    );
    for name in extra {
        row.push(',');
        if let Some((_, v)) = m.env_log.iter().find(|(n, _)| n == name) {
            let _ = write!(row, "{v}");
        }
    }
    row
}

/// Draws `curves/<column>.png` for every column of `metrics.csv` that has numbers.
pub fn write_curves(run_dir: &Path) -> Result<usize, EnvError> {
    let csv = run_dir.join("metrics.csv");
    let text = std::fs::read_to_string(&csv).map_err(|e| io_err(&csv, e))?;
    let mut lines = text.lines();
    let Some(header) = lines.next() else {
        return Ok(0);
    };
    let cols: Vec<&str> = header.split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let dir = run_dir.join("curves");
    std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
    let mut written = 0;
    for (c, name) in cols.iter().enumerate().skip(1) {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| {
                let x: f64 = r.first()?.parse().ok()?;
                let y: f64 = r.get(c)?.parse().ok()?;
                Some((x, y))
            })
            .collect();
        if pts.is_empty() {
            continue;
        }
        let file = name.replace('/', "__");
        let x_name = cols.first().copied().unwrap_or("iteration");
        write_chart(&dir.join(format!("{file}.png")), name, x_name, &pts)?;
        written += 1;
    }
    Ok(written)
}

/// Called after every iteration with the report and the env (for live edits through
/// [`ManagerEnv::apply_edit`] or reading the term table).
pub type Progress<'p> = dyn FnMut(&IterationReport<'_>, &mut ManagerEnv) + Send + 'p;

/// Runs PPO on the task of `cfg` (resolved and validated), writing a run directory under
/// `runs_dir`. `progress` is called after every iteration.
pub fn train(
    cfg: &TaskConfig,
    runs_dir: &Path,
    progress: &mut Progress<'_>,
) -> Result<TrainSummary, EnvError> {
    let env = ManagerEnv::new(cfg)?;
    train_with_env(cfg, env, runs_dir, progress)
}

/// As [`train`], on an env the caller built (e.g. with [`ManagerEnv::add_hook`] recording
/// hooks attached). `cfg` must be the env's config.
pub fn train_with_env(
    cfg: &TaskConfig,
    env: ManagerEnv,
    runs_dir: &Path,
    progress: &mut Progress<'_>,
) -> Result<TrainSummary, EnvError> {
    let run_dir = new_run_dir(cfg, runs_dir)?;
    train_in_run_dir(cfg, env, runs_dir, run_dir, progress)
}

/// Creates a new run directory `runs_dir/<experiment>/<UTC time>[_<run_name>][-k]/` (`-k` when
/// the name is taken) and returns it.
pub fn new_run_dir(cfg: &TaskConfig, runs_dir: &Path) -> Result<PathBuf, EnvError> {
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let mut name = utc_stamp(now);
    if !cfg.agent.run_name.is_empty() {
        name = format!("{name}_{}", cfg.agent.run_name);
    }
    let exp_dir = runs_dir.join(experiment_name(cfg));
    let mut run_dir = exp_dir.join(&name);
    let mut k = 1;
    while run_dir.exists() {
        run_dir = exp_dir.join(format!("{name}-{k}"));
        k += 1;
    }
    std::fs::create_dir_all(&run_dir).map_err(|e| io_err(&run_dir, e))?;
    Ok(run_dir)
}

/// As [`train_with_env`], into a run directory the caller made with [`new_run_dir`] (so it can
/// put files there, e.g. a recording, before training starts). Runs a [`Trainer`] to the end.
pub fn train_in_run_dir(
    cfg: &TaskConfig,
    env: ManagerEnv,
    runs_dir: &Path,
    run_dir: PathBuf,
    progress: &mut Progress<'_>,
) -> Result<TrainSummary, EnvError> {
    let mut trainer = Trainer::new(cfg, env, runs_dir, run_dir)?;
    while !trainer.is_done() {
        trainer.run_iteration_with(None, progress)?;
    }
    trainer.finish()
}

/// Called before every env step of a rollout with the env at that step boundary (after the
/// previous step's auto-resets, before the policy's actions are applied). A GUI session uses it
/// to pause the trainer, apply live edits and pushes, and read frames; it may block. It must not
/// change the env's shape (env count, observation or action sizes).
pub type StepGate<'g> = dyn FnMut(&mut ManagerEnv) + Send + 'g;

/// The env seen through a [`StepGate`]: every call is forwarded unchanged, `step` calls the
/// gate first.
struct Gated<'a, 'g> {
    env: &'a mut ManagerEnv,
    gate: &'a mut StepGate<'g>,
}

impl VecEnv for Gated<'_, '_> {
    fn spec(&self) -> &crate::rl::vec_env::EnvSpec {
        self.env.spec()
    }
    fn reset_all(&mut self, seed: u64) {
        self.env.reset_all(seed);
    }
    fn observations(&self, group: &str) -> Option<&[f32]> {
        self.env.observations(group)
    }
    fn step(&mut self, actions: &[f32]) -> crate::rl::vec_env::StepResult<'_> {
        (self.gate)(self.env);
        self.env.step(actions)
    }
    fn drain_log(&mut self) -> Vec<(String, f64)> {
        self.env.drain_log()
    }
    fn symmetry(&self) -> Result<crate::rl::symmetry::Symmetry, String> {
        self.env.symmetry()
    }
    fn save_state(&self) -> Option<Vec<u8>> {
        self.env.save_state()
    }
    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.env.load_state(bytes)
    }
}

/// A training run driven one iteration at a time: what [`train_in_run_dir`] loops over, and
/// what a GUI session owns to train while it is watched (`mpcrl gui <task> --train`).
///
/// [`Trainer::new`] writes `config.toml` and the `metrics.csv` header; each
/// [`Trainer::run_iteration`] collects a rollout, updates, appends a CSV row and writes
/// `model_<i>.pt` every `agent.save_interval` iterations; [`Trainer::finish`] writes the last
/// checkpoint and the PNG curves. With `agent.num_threads > 0` every iteration runs in its own
/// rayon pool of that many threads (same seed + same thread count = bit-identical runs).
pub struct Trainer {
    cfg: TaskConfig,
    env: ManagerEnv,
    runner: OnPolicyRunner,
    run_dir: PathBuf,
    resumed_from: Option<PathBuf>,
    pool: Option<rayon::ThreadPool>,
    extra: Vec<String>,
    csv: std::fs::File,
    csv_path: PathBuf,
    start: Instant,
    last_ck: Option<PathBuf>,
    saved_at: u32,
    by_clock: bool,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("task", &self.cfg.task)
            .field("run_dir", &self.run_dir)
            .field("iteration", &self.runner.iteration())
            .finish_non_exhaustive()
    }
}

fn in_pool<R: Send>(pool: Option<&rayon::ThreadPool>, op: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(op),
        None => op(),
    }
}

impl Trainer {
    /// Starts a run of `cfg` (resolved and validated; the env's config) on `env` in `run_dir`
    /// (made with [`new_run_dir`] under `runs_dir`): builds the learner (or loads the resume
    /// checkpoint, `agent.resume`), writes `config.toml` and the `metrics.csv` header.
    pub fn new(
        cfg: &TaskConfig,
        mut env: ManagerEnv,
        runs_dir: &Path,
        run_dir: PathBuf,
    ) -> Result<Self, EnvError> {
        let start = Instant::now();
        let threads = cfg.agent.num_threads;
        let pool = if threads > 0 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .map_err(|e| {
                        EnvError::Learner(format!(
                            "thread pool of {threads} (agent.num_threads): {e}"
                        ))
                    })?,
            )
        } else {
            None
        };
        let (runner, resumed_from) = in_pool(pool.as_ref(), || -> Result<_, EnvError> {
            if cfg.agent.resume {
                let ck = resume_checkpoint(cfg, runs_dir)?;
                let spec = env.spec().clone();
                let r =
                    OnPolicyRunner::load_checkpoint(&ck, &spec, Some(&mut env)).map_err(learner)?;
                // Curricula continue where the checkpointed run was.
                env.set_global_step(u64::from(r.iteration()) * cfg.agent.num_steps_per_env as u64);
                Ok((r, Some(ck)))
            } else {
                Ok((
                    OnPolicyRunner::new(env.spec(), to_ppo_config(cfg), cfg.agent.seed)
                        .map_err(learner)?,
                    None,
                ))
            }
        })?;
        let cfg_path = run_dir.join("config.toml");
        std::fs::write(&cfg_path, tasks::to_toml_string(cfg)?).map_err(|e| io_err(&cfg_path, e))?;
        let extra = metric_columns(cfg);
        let csv_path = run_dir.join("metrics.csv");
        let mut csv = std::fs::File::create(&csv_path).map_err(|e| io_err(&csv_path, e))?;
        let mut header = BASE_COLUMNS.join(",");
        for c in &extra {
            header.push(',');
            header.push_str(c);
        }
        writeln!(csv, "{header}").map_err(|e| io_err(&csv_path, e))?;
        Ok(Self {
            cfg: cfg.clone(),
            env,
            runner,
            run_dir,
            resumed_from,
            pool,
            extra,
            csv,
            csv_path,
            start,
            last_ck: None,
            saved_at: u32::MAX,
            by_clock: false,
        })
    }

    /// True once `agent.max_iterations` iterations are done or `agent.max_wall_secs` ended the run.
    pub fn is_done(&self) -> bool {
        self.by_clock || self.runner.iteration() >= self.cfg.agent.max_iterations
    }

    /// One iteration with no gate and no progress callback.
    pub fn run_iteration(&mut self) -> Result<IterationMetrics, EnvError> {
        self.run_iteration_with(None, &mut |_, _| {})
    }

    /// One iteration: collect a rollout (calling `gate` before every env step), update, append
    /// the CSV row, call `progress`, then write `model_<i>.pt` when `i` is a multiple of
    /// `agent.save_interval`. Without a gate the env is stepped directly, exactly as `mpcrl
    /// train` does.
    pub fn run_iteration_with(
        &mut self,
        gate: Option<&mut StepGate<'_>>,
        progress: &mut Progress<'_>,
    ) -> Result<IterationMetrics, EnvError> {
        let Self {
            runner, env, pool, ..
        } = self;
        let m = in_pool(pool.as_ref(), || match gate {
            Some(gate) => runner.learn_iteration(&mut Gated { env, gate }),
            None => runner.learn_iteration(env),
        })
        .map_err(learner)?;
        let wall = self.start.elapsed().as_secs_f64();
        writeln!(self.csv, "{}", csv_row(&m, wall, &self.extra))
            .map_err(|e| io_err(&self.csv_path, e))?;
        let it = self.runner.iteration();
        progress(
            &IterationReport {
                iteration: it,
                max_iterations: self.cfg.agent.max_iterations,
                metrics: &m,
                elapsed_secs: wall,
                run_dir: &self.run_dir,
            },
            &mut self.env,
        );
        if it.is_multiple_of(self.cfg.agent.save_interval.max(1)) {
            self.save_checkpoint(it)?;
        }
        if self.cfg.agent.max_wall_secs > 0.0 && wall >= self.cfg.agent.max_wall_secs {
            self.by_clock = true;
        }
        Ok(m)
    }

    fn save_checkpoint(&mut self, it: u32) -> Result<(), EnvError> {
        let p = self.run_dir.join(checkpoint_file_name(it));
        self.runner
            .save_checkpoint(&p, Some(&self.env))
            .map_err(learner)?;
        self.last_ck = Some(p);
        self.saved_at = it;
        Ok(())
    }

    /// The env being trained.
    pub fn env(&self) -> &ManagerEnv {
        &self.env
    }

    /// The env being trained, for live edits ([`ManagerEnv::apply_edit`]) between iterations.
    pub fn env_mut(&mut self) -> &mut ManagerEnv {
        &mut self.env
    }

    /// The learner.
    pub fn runner(&self) -> &OnPolicyRunner {
        &self.runner
    }

    /// The run's config (as written to `config.toml`).
    pub fn config(&self) -> &TaskConfig {
        &self.cfg
    }

    /// The run directory.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    /// Iterations completed (including resumed ones).
    pub fn iteration(&self) -> u32 {
        self.runner.iteration()
    }

    /// Wall-clock seconds since [`Trainer::new`].
    pub fn elapsed_secs(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Ends the run: writes the last checkpoint (if the last iteration did not), closes
    /// `metrics.csv` and draws `curves/*.png`.
    pub fn finish(self) -> Result<TrainSummary, EnvError> {
        self.finish_keep_env().map(|(summary, _)| summary)
    }

    /// As [`Trainer::finish`], handing back the env in its final state (a GUI keeps showing it).
    pub fn finish_keep_env(mut self) -> Result<(TrainSummary, ManagerEnv), EnvError> {
        let it = self.runner.iteration();
        if self.saved_at != it {
            self.save_checkpoint(it)?;
        }
        let Self {
            runner,
            env,
            run_dir,
            csv,
            last_ck,
            by_clock,
            resumed_from,
            start,
            ..
        } = self;
        drop(csv);
        write_curves(&run_dir)?;
        let last_checkpoint = last_ck.unwrap_or_else(|| run_dir.join(checkpoint_file_name(it)));
        let summary = TrainSummary {
            iterations: it,
            total_env_steps: runner.total_env_steps(),
            last_checkpoint,
            stopped_by_wall_clock: by_clock,
            resumed_from,
            wall_secs: start.elapsed().as_secs_f64(),
            run_dir,
        };
        Ok((summary, env))
    }
}

/// The config a checkpoint was trained with: `config.toml` beside it if present, else the
/// task preset; then the overrides.
pub fn config_for_checkpoint(
    task: &str,
    checkpoint: &Path,
    overrides: &[String],
) -> Result<TaskConfig, EnvError> {
    let beside = checkpoint.parent().map(|d| d.join("config.toml"));
    let base = match beside {
        Some(p) if p.is_file() => {
            let text = std::fs::read_to_string(&p).map_err(|e| io_err(&p, e))?;
            let mut c = tasks::from_toml_str(&text, &p.display().to_string())?;
            let canonical = tasks::canonical_task_name(task).unwrap_or(task);
            if !c.task.is_empty() && c.task != canonical {
                return Err(EnvError::Config(super::error::ConfigError::Invalid {
                    path: "task".into(),
                    got: canonical.to_string(),
                    expected: format!("the checkpoint's task `{}` ({})", c.task, p.display()),
                }));
            }
            c.task = canonical.to_string();
            c
        }
        _ => tasks::preset(task)?,
    };
    Ok(tasks::apply_override_args(&base, overrides)?)
}

/// Reads a checkpoint as a policy for inference at any batch size (the env count of the run
/// that saved it need not match).
pub fn load_policy(checkpoint: &Path) -> Result<OnPolicyRunner, EnvError> {
    let ck = crate::rl::checkpoint::Checkpoint::read(checkpoint).map_err(learner)?;
    let h = &ck.header;
    let group = |name: &str, dim: usize| crate::rl::vec_env::ObsGroupSpec {
        name: name.to_string(),
        dim,
        terms: vec![(name.to_string(), dim)],
    };
    let spec = crate::rl::vec_env::EnvSpec {
        num_envs: h.env_num_envs,
        action_dim: h.env_action_dim,
        obs_groups: vec![
            group(&h.config.actor_obs_group, h.actor_shape.input_dim),
            group(&h.config.critic_obs_group, h.critic_shape.input_dim),
        ],
        step_dt_secs: 0.02,
        max_episode_steps: 1,
    };
    ck.into_runner(&spec, None).map_err(learner)
}

/// Fails when a loaded policy's actor inputs or action count do not match the env's (names the
/// checkpoint and both shapes).
pub fn check_policy_fits(
    env: &ManagerEnv,
    runner: &OnPolicyRunner,
    checkpoint: &Path,
) -> Result<(), EnvError> {
    let want = runner.env_spec().group("actor").map(|g| g.dim);
    let have = env.spec().group("actor").map(|g| g.dim);
    if want != have || runner.env_spec().action_dim != env.spec().action_dim {
        return Err(EnvError::Learner(format!(
            "checkpoint {} expects actor observations of {:?} and {} actions; the task gives {:?} and {}",
            checkpoint.display(),
            want,
            runner.env_spec().action_dim,
            have,
            env.spec().action_dim
        )));
    }
    Ok(())
}

/// Rollout statistics of `play`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlayReport {
    /// Policy steps per env.
    pub steps: u32,
    /// Envs.
    pub num_envs: usize,
    /// Mean step reward.
    pub mean_step_reward: f64,
    /// Episodes that ended in a terminal state (falls).
    pub falls: u64,
    /// Episodes that timed out.
    pub timeouts: u64,
    /// RMSE of body v_x, v_y, ω_z against the command over all steps.
    pub rmse: [f64; 3],
    /// Mean of the tracking metrics exp(−e²/σ²) (lin, ang).
    pub tracking: [f64; 2],
}

/// Headless rollouts of a checkpoint (deterministic actions, no observation noise).
pub fn play(cfg: &TaskConfig, checkpoint: &Path, steps: u32) -> Result<PlayReport, EnvError> {
    play_with_hooks(cfg, checkpoint, steps, Vec::new())
}

/// As [`play`], with step hooks (a recorder, a rerun sink) attached to the play env; the hooks
/// only read, so the report is the same as without them.
pub fn play_with_hooks(
    cfg: &TaskConfig,
    checkpoint: &Path,
    steps: u32,
    hooks: Vec<Box<dyn crate::env::manager_env::StepHook>>,
) -> Result<PlayReport, EnvError> {
    let mut cfg = cfg.clone();
    tasks::to_play_mode(&mut cfg);
    let mut env = ManagerEnv::new(&cfg)?;
    let runner = load_policy(checkpoint)?;
    check_policy_fits(&env, &runner, checkpoint)?;
    for h in hooks {
        env.add_hook(h);
    }
    let n = env.spec().num_envs;
    let mut rep = PlayReport {
        steps,
        num_envs: n,
        ..PlayReport::default()
    };
    let mut sq = [0.0f64; 3];
    let mut count = 0u64;
    let mut reward = 0.0f64;
    for _ in 0..steps {
        let obs = env.observations("actor").unwrap_or(&[]).to_vec();
        let a = runner.act_inference(&obs, n).map_err(learner)?;
        let r = env.step(&a);
        reward += r.rewards.iter().map(|x| *x as f64).sum::<f64>();
        rep.falls += r.terminated.iter().filter(|t| **t).count() as u64;
        rep.timeouts += r.truncated.iter().filter(|t| **t).count() as u64;
        accumulate_errors(&env, &mut sq, &mut count);
    }
    let c = count.max(1) as f64;
    rep.rmse = sq.map(|s| (s / c).sqrt());
    rep.mean_step_reward = reward / (steps.max(1) as f64 * n.max(1) as f64);
    let log = env.drain_log();
    let get = |k: &str| {
        log.iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| *v)
            .unwrap_or(0.0)
    };
    rep.tracking = [get("Metrics/track_lin_vel"), get("Metrics/track_ang_vel")];
    Ok(rep)
}

/// Body-frame (v_x, v_y, ω_z) of env `e`, or `None` on the first step of an episode (the
/// state just after a reset says nothing about tracking).
fn body_twist(env: &ManagerEnv, e: usize) -> Option<[f32; 3]> {
    let f = env.frame(e)?;
    if env.episode_step(e) == 0 {
        return None;
    }
    let v = quat_rotate_inv(f.base_quat_xyzw, f.base_lin_vel_world_m_s);
    let w = quat_rotate_inv(f.base_quat_xyzw, f.base_ang_vel_world_rad_s);
    Some([v[0], v[1], w[2]])
}

/// One deterministic policy step on `env`; returns (falls, ended episodes) of that step.
fn policy_step(env: &mut ManagerEnv, runner: &OnPolicyRunner) -> Result<(u64, u64), EnvError> {
    let n = env.spec().num_envs;
    let obs = env.observations("actor").unwrap_or(&[]).to_vec();
    let a = runner.act_inference(&obs, n).map_err(learner)?;
    let r = env.step(&a);
    let falls = r.terminated.iter().filter(|t| **t).count() as u64;
    let ended = r
        .terminated
        .iter()
        .zip(r.truncated)
        .filter(|(a, b)| **a || **b)
        .count() as u64;
    Ok((falls, ended))
}

fn accumulate_errors(env: &ManagerEnv, sq: &mut [f64; 3], count: &mut u64) {
    for e in 0..env.spec().num_envs {
        let (Some(t), Some(cmd)) = (body_twist(env, e), env.commands().get(e)) else {
            continue;
        };
        for i in 0..3 {
            sq[i] += ((t[i] - cmd[i]) as f64).powi(2);
        }
        *count += 1;
    }
}

/// One row of the velocity-tracking table.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityRow {
    /// "in-distribution" or "ood +50 %".
    pub distribution: String,
    /// RMSE v_x [m/s], v_y [m/s], ω_z [rad/s].
    pub rmse: [f64; 3],
    /// Episodes that ended in a fall, and all episodes (falls + time-outs + still running).
    pub falls: u64,
    /// Env-episodes evaluated.
    pub episodes: u64,
}

/// Velocity-tracking RMSE (spec §7.1) for the training ranges and ranges 50 % wider.
/// The env config of one velocity-RMSE evaluation: commands drawn from `ranges` only (no
/// standing or heading-controlled envs, and no command curriculum, whose stage 0 would
/// otherwise replace the ranges at the evaluation's step 0), no pushes, no observation noise.
pub fn velocity_eval_config(cfg: &TaskConfig, ranges: VelocityRanges) -> TaskConfig {
    let mut c = cfg.clone();
    c.env.events.push_robot.enabled = false;
    c.env.observations.actor.enable_noise = false;
    c.env.commands.twist.ranges = ranges;
    c.env.commands.twist.rel_standing_envs = 0.0;
    c.env.commands.twist.rel_heading_envs = 0.0;
    c.env.curriculum.command_stages.clear();
    c.env.curriculum.push_stages.clear();
    c
}

pub fn eval_velocity_rmse(
    cfg: &TaskConfig,
    checkpoint: &Path,
    steps: u32,
) -> Result<Vec<VelocityRow>, EnvError> {
    let base = cfg.env.commands.twist.ranges.clone();
    let widen = |r: [f32; 2]| [1.5 * r[0], 1.5 * r[1]];
    let ood = VelocityRanges {
        lin_vel_x_m_s: widen(base.lin_vel_x_m_s),
        lin_vel_y_m_s: widen(base.lin_vel_y_m_s),
        ang_vel_z_rad_s: widen(base.ang_vel_z_rad_s),
        heading_rad: base.heading_rad,
    };
    let mut rows = Vec::new();
    for (label, ranges) in [("in-distribution", base), ("ood +50 %", ood)] {
        let c = velocity_eval_config(cfg, ranges);
        let mut env = ManagerEnv::new(&c)?;
        let runner = load_policy(checkpoint)?;
        check_policy_fits(&env, &runner, checkpoint)?;
        let n = env.spec().num_envs;
        let mut sq = [0.0; 3];
        let mut count = 0;
        let mut falls = 0;
        let mut ended = 0;
        for _ in 0..steps {
            let (f, e) = policy_step(&mut env, &runner)?;
            falls += f;
            ended += e;
            accumulate_errors(&env, &mut sq, &mut count);
        }
        let still_running = (0..n).filter(|&e| env.episode_step(e) > 0).count() as u64;
        let cnt = count.max(1) as f64;
        rows.push(VelocityRow {
            distribution: label.to_string(),
            rmse: sq.map(|s| (s / cnt).sqrt()),
            falls,
            episodes: ended + still_running,
        });
    }
    Ok(rows)
}

/// One row of the command-response sweep: a fixed command held by every env.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    /// The swept axis: 0 = v_x, 1 = v_y, 2 = ω_z.
    pub axis: usize,
    /// The command (v_x [m/s], v_y [m/s], ω_z [rad/s]); the other two axes are 0.
    pub command: [f32; 3],
    /// Mean body-frame response (v_x, v_y, ω_z) over all env steps after the first of an
    /// episode.
    pub mean_response: [f64; 3],
    /// RMSE of v_x, v_y, ω_z against the command over the same steps.
    pub rmse: [f64; 3],
    /// Episodes that ended in a fall, and all episodes.
    pub falls: u64,
    /// Env-episodes evaluated.
    pub episodes: u64,
}

/// Command response: for `points` commands per axis, evenly spaced over the training range
/// of that axis (the other two axes 0), every env holds the command for `steps` policy steps
/// (no resampling, standing or heading envs, pushes, noise or curricula); reports the mean
/// body-frame velocity reached and the RMSE per axis. A policy that ignores its command shows
/// the same mean response in every row.
pub fn eval_velocity_sweep(
    cfg: &TaskConfig,
    checkpoint: &Path,
    steps: u32,
    points: usize,
) -> Result<Vec<SweepRow>, EnvError> {
    let ranges = cfg.env.commands.twist.ranges.clone();
    let axes = [
        ranges.lin_vel_x_m_s,
        ranges.lin_vel_y_m_s,
        ranges.ang_vel_z_rad_s,
    ];
    let runner = load_policy(checkpoint)?;
    let c = velocity_eval_config(cfg, ranges);
    let mut rows = Vec::new();
    for (axis, range) in axes.iter().enumerate() {
        if range[0] == range[1] && range[0] == 0.0 {
            continue;
        }
        let k = points.max(2);
        for p in 0..k {
            let value = range[0] + (range[1] - range[0]) * p as f32 / (k - 1) as f32;
            let mut command = [0.0f32; 3];
            command[axis] = value;
            let mut env = ManagerEnv::new(&c)?;
            check_policy_fits(&env, &runner, checkpoint)?;
            let n = env.spec().num_envs;
            for e in 0..n {
                env.commands_mut().set_fixed(e, Some(command));
            }
            let (mut sum, mut sq, mut count) = ([0.0f64; 3], [0.0f64; 3], 0u64);
            let (mut falls, mut ended) = (0u64, 0u64);
            for _ in 0..steps {
                let (f, e) = policy_step(&mut env, &runner)?;
                falls += f;
                ended += e;
                for e in 0..n {
                    let Some(twist) = body_twist(&env, e) else {
                        continue;
                    };
                    for (i, x) in twist.into_iter().enumerate() {
                        sum[i] += x as f64;
                        sq[i] += ((x - command[i]) as f64).powi(2);
                    }
                    count += 1;
                }
            }
            let still_running = (0..n).filter(|&e| env.episode_step(e) > 0).count() as u64;
            let cnt = count.max(1) as f64;
            rows.push(SweepRow {
                axis,
                command,
                mean_response: sum.map(|s| s / cnt),
                rmse: sq.map(|s| (s / cnt).sqrt()),
                falls,
                episodes: ended + still_running,
            });
        }
    }
    Ok(rows)
}

/// Largest survived push per direction (spec §7.2).
#[derive(Debug, Clone, PartialEq)]
pub struct PushRow {
    /// Direction in the robot's yaw frame [deg] (0 = forward, 90 = left).
    pub direction_deg: u32,
    /// Largest force magnitude survived with every smaller one survived too [N] (0 = none).
    pub largest_survived_n: f32,
    /// Magnitudes tried [N].
    pub tried_n: Vec<f32>,
}

/// Push recovery: standing (zero command), a horizontal force of `duration_secs` on the base
/// 1 s into the episode, success = no fall in the following 2 s. One env per magnitude.
pub fn eval_push_recovery(
    cfg: &TaskConfig,
    checkpoint: &Path,
    magnitudes_n: &[f32],
    duration_secs: f32,
) -> Result<Vec<PushRow>, EnvError> {
    let mut rows = Vec::new();
    for dir in [0u32, 90, 180, 270] {
        let mut c = cfg.clone();
        c.env.scene.num_envs = magnitudes_n.len().max(1);
        c.env.events.push_robot.enabled = false;
        c.env.events.reset_base.yaw_half_range_rad = 0.0;
        c.env.observations.actor.enable_noise = false;
        c.env.episode_length_secs = 4.0;
        c.agent.algorithm.num_mini_batches = 1;
        let mut env = ManagerEnv::new(&c)?;
        let runner = load_policy(checkpoint)?;
        check_policy_fits(&env, &runner, checkpoint)?;
        let n = env.spec().num_envs;
        for e in 0..n {
            env.commands_mut().set_fixed(e, Some([0.0; 3]));
        }
        let dt = env.spec().step_dt_secs;
        let push_step = (1.0 / dt).round() as u32;
        let end_step = push_step + (2.0 / dt).round() as u32;
        let mut fell = vec![false; n];
        for k in 0..end_step {
            if k == push_step {
                for (e, mag) in magnitudes_n.iter().enumerate() {
                    let yaw = env
                        .frame(e)
                        .map(|f| super::math::yaw_of(f.base_quat_xyzw))
                        .unwrap_or(0.0);
                    let a = yaw + (dir as f32).to_radians();
                    let push = mpcrl_sim::Push::Force {
                        force_world_n: [mag * a.cos(), mag * a.sin(), 0.0],
                        duration_secs,
                    };
                    env.push(e, push)?;
                }
            }
            let obs = env.observations("actor").unwrap_or(&[]).to_vec();
            let a = runner.act_inference(&obs, n).map_err(learner)?;
            let r = env.step(&a);
            for (f, t) in fell.iter_mut().zip(r.terminated) {
                *f |= *t;
            }
        }
        let mut order: Vec<(f32, bool)> = magnitudes_n
            .iter()
            .copied()
            .zip(fell.iter().copied())
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut largest = 0.0;
        for (m, f) in &order {
            if *f {
                break;
            }
            largest = *m;
        }
        rows.push(PushRow {
            direction_deg: dir,
            largest_survived_n: largest,
            tried_n: order.iter().map(|o| o.0).collect(),
        });
    }
    Ok(rows)
}

/// Exports the actor of a checkpoint (with its observation normaliser) to ONNX; no MPC.
pub fn export_onnx(checkpoint: &Path, onnx: &Path) -> Result<(), EnvError> {
    load_policy(checkpoint)?.export_onnx(onnx).map_err(learner)
}
