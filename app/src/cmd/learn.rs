//! `mpcrl train | play | eval | export`: thin shells over `mpcrl_learn::env::train`.
//!
//! Every subcommand that takes a task accepts dotted config overrides after the task name
//! (`--env.scene.num-envs 64 --agent.max-iterations 10 --seed 7`, kebab- or snake-case,
//! `True/False` for booleans), plus its own flags listed in its help.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mpcrl_learn::env::{tasks, train};

/// A command's own flags as `(name, value)` pairs, in the order given.
type OwnFlags = Vec<(String, Option<String>)>;

/// Splits `rest` into this command's own flags (`names`, each taking one value, or none when
/// listed in `switches`) and the dotted overrides.
fn split_flags(
    rest: &[String],
    names: &[&str],
    switches: &[&str],
) -> anyhow::Result<(OwnFlags, Vec<String>)> {
    split_flags_opt(rest, names, switches, &[])
}

/// [`split_flags`] plus flags whose value is optional (`optional`: `--rerun` alone, or
/// `--rerun ADDR` / `--rerun=ADDR` when the next argument is not a flag).
fn split_flags_opt(
    rest: &[String],
    names: &[&str],
    switches: &[&str],
    optional: &[&str],
) -> anyhow::Result<(OwnFlags, Vec<String>)> {
    let mut own = Vec::new();
    let mut overrides = Vec::new();
    let mut i = 0;
    while let Some(arg) = rest.get(i) {
        let (key, inline) = match arg.split_once('=') {
            Some((k, v)) => (k.to_string(), Some(v.to_string())),
            None => (arg.clone(), None),
        };
        let bare = key.trim_start_matches("--");
        if key.starts_with("--") && switches.contains(&bare) {
            own.push((bare.to_string(), None));
        } else if key.starts_with("--") && optional.contains(&bare) {
            let value = match inline {
                Some(v) => Some(v),
                None => match rest.get(i + 1) {
                    Some(next) if !next.starts_with("--") => {
                        i += 1;
                        Some(next.clone())
                    }
                    _ => None,
                },
            };
            own.push((bare.to_string(), value));
        } else if key.starts_with("--") && names.contains(&bare) {
            let value = match inline {
                Some(v) => v,
                None => {
                    i += 1;
                    rest.get(i)
                        .cloned()
                        .with_context(|| format!("`{key}` needs a value"))?
                }
            };
            own.push((bare.to_string(), Some(value)));
        } else {
            overrides.push(arg.clone());
        }
        i += 1;
    }
    Ok((own, overrides))
}

fn flag(own: &[(String, Option<String>)], name: &str) -> Option<String> {
    own.iter()
        .rev()
        .find(|(n, _)| n == name)
        .and_then(|(_, v)| v.clone())
}

fn switch(own: &[(String, Option<String>)], name: &str) -> bool {
    own.iter().any(|(n, _)| n == name)
}

/// Own flags of the rerun sink (`--rerun [ADDR]` takes an optional value).
const RERUN_FLAGS: [&str; 2] = ["rerun-save", "rerun-max-envs"];
const RERUN_OPTIONAL: [&str; 1] = ["rerun"];

/// The rerun sink of `--rerun [ADDR]` / `--rerun-save PATH` / `--rerun-max-envs N`, if asked for.
fn rerun_sink(
    own: &[(String, Option<String>)],
    task: &str,
) -> anyhow::Result<Option<mpcrl_app::rerun_sink::RerunSink>> {
    let connect = switch(own, "rerun").then(|| {
        flag(own, "rerun").unwrap_or_else(|| mpcrl_app::rerun_sink::DEFAULT_VIEWER_URL.to_string())
    });
    let max_envs = match flag(own, "rerun-max-envs") {
        Some(v) => v
            .parse()
            .with_context(|| format!("--rerun-max-envs {v}: expected a whole number of envs"))?,
        None => mpcrl_app::rerun_sink::DEFAULT_MAX_ENVS,
    };
    let options = super::record::rerun_options(
        connect,
        flag(own, "rerun-save").map(PathBuf::from),
        max_envs,
        task,
    )?;
    Ok(options.as_ref().map(mpcrl_app::rerun_sink::RerunSink::open))
}

/// Arguments of `mpcrl train`.
#[derive(Debug, Args)]
#[command(
    after_help = "Own flags: --runs-dir DIR (default runs), --config FILE.toml (overlaid on the preset), \
--no-progress, --rerun [ADDR], --rerun-save FILE.rrd, --rerun-max-envs N (default 4). Everything else is a dotted override, e.g. --env.scene.num-envs 64 --agent.max-iterations 10 \
--agent.resume True --agent.load-run <run> --agent.load-checkpoint model_<i>.pt --seed 7"
)]
pub struct TrainArgs {
    /// Registered task (`MPC-Guided-Locomotion-Biped`, `Locomotion-Biped`, `…-Themis`; the seed's
    /// `Mjlab-…` names are aliases).
    pub task: String,
    /// Dotted overrides and the flags listed below.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

fn resolve_with_file(
    task: &str,
    file: Option<String>,
    overrides: &[String],
) -> anyhow::Result<mpcrl_learn::env::config::TaskConfig> {
    let base = match file {
        Some(f) => {
            let text = std::fs::read_to_string(&f).with_context(|| format!("reading {f}"))?;
            let mut c = tasks::from_toml_str(&text, &f)?;
            let canonical = tasks::canonical_task_name(task).with_context(|| {
                format!(
                    "unknown task `{task}`; registered: {}",
                    tasks::TASKS.join(", ")
                )
            })?;
            c.task = canonical.to_string();
            c
        }
        None => tasks::preset(task)?,
    };
    Ok(tasks::apply_override_args(&base, overrides)?)
}

impl TrainArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let names = [&["runs-dir", "config"][..], &RERUN_FLAGS[..]].concat();
        let (own, overrides) =
            split_flags_opt(&self.rest, &names, &["no-progress"], &RERUN_OPTIONAL)?;
        let cfg = resolve_with_file(&self.task, flag(&own, "config"), &overrides)?;
        let rerun = rerun_sink(&own, &cfg.task)?;
        let runs_dir = PathBuf::from(flag(&own, "runs-dir").unwrap_or_else(|| "runs".to_string()));
        let bar = ProgressBar::new(cfg.agent.max_iterations as u64);
        if switch(&own, "no-progress") {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:30} it {pos}/{len} | {msg} | {elapsed_precise} ETA {eta_precise}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        eprintln!(
            "training {} on {} envs × {} steps, {} iterations max",
            cfg.task, cfg.env.scene.num_envs, cfg.agent.num_steps_per_env, cfg.agent.max_iterations
        );
        let TrainingRun {
            env,
            run_dir,
            recording,
            rec,
        } = start_training_run(&cfg, &runs_dir, rerun.as_ref())?;
        let save_every = cfg.agent.save_interval.max(1);
        let mut rec_error: Option<anyhow::Error> = None;
        let mut progress =
            |r: &train::IterationReport<'_>,
             env: &mut mpcrl_learn::env::manager_env::ManagerEnv| {
                let m = r.metrics;
                let reward = m
                    .mean_episode_reward
                    .map(|v| format!("{v:.2}"))
                    .unwrap_or_else(|| "–".into());
                bar.set_position(r.iteration as u64);
                bar.set_message(format!(
                    "{:.0} steps/s | mean reward {reward}",
                    m.steps_per_sec
                ));
                let step = env.global_step();
                let rec = if rec_error.is_none() {
                    Some(&rec)
                } else {
                    None
                };
                if let Err(e) = log_training_iteration(rec, rerun.as_ref(), r, step, save_every) {
                    bar.println(format!(
                        "warning: recording stopped ({e:#}); training goes on"
                    ));
                    rec_error = Some(e);
                }
            };
        let summary = train::train_in_run_dir(&cfg, env, &runs_dir, run_dir, &mut progress)?;
        bar.finish_and_clear();
        if let Some(sink) = &rerun {
            match sink.finish() {
                Ok(()) => println!("rerun: {}", sink.target()),
                Err(e) => println!("rerun: incomplete ({e})"),
            }
        }
        match rec_error {
            Some(e) => println!("recording: incomplete ({e:#}): {}", recording.display()),
            None => {
                let rs = rec.finish()?;
                println!(
                    "recording: {} ({} chunks, {} bytes)",
                    recording.display(),
                    rs.chunks,
                    rs.file_bytes
                );
            }
        }
        println!("run directory: {}", summary.run_dir.display());
        println!("iterations: {}", summary.iterations);
        println!("env steps: {}", summary.total_env_steps);
        println!("wall time: {:.1} s", summary.wall_secs);
        println!("last checkpoint: {}", summary.last_checkpoint.display());
        if let Some(r) = &summary.resumed_from {
            println!("resumed from: {}", r.display());
        }
        if summary.stopped_by_wall_clock {
            println!(
                "stopped by agent.max_wall_secs = {}",
                cfg.agent.max_wall_secs
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Envs of a training run written to its `recording.mcap` at every step (all envs would be
/// ≈ 1 KB per env per step: gigabytes for a full run).
const RECORDED_TRAINING_ENVS: usize = 4;

/// A training run's env with its recorder (and rerun sink) attached, its directory and its
/// `recording.mcap`, as `mpcrl train` and `mpcrl gui --train` make them.
pub(crate) struct TrainingRun {
    pub env: mpcrl_learn::env::manager_env::ManagerEnv,
    pub run_dir: PathBuf,
    pub recording: PathBuf,
    pub rec: super::record::McapHandle,
}

/// Builds the env of `cfg` and its run directory first, so the recording lives in the run
/// directory from the first step; the rerun sink's hook is added when there is one.
pub(crate) fn start_training_run(
    cfg: &mpcrl_learn::env::config::TaskConfig,
    runs_dir: &std::path::Path,
    rerun: Option<&mpcrl_app::rerun_sink::RerunSink>,
) -> anyhow::Result<TrainingRun> {
    let mut env = mpcrl_learn::env::manager_env::ManagerEnv::new(cfg)?;
    let run_dir = train::new_run_dir(cfg, runs_dir)?;
    let recording = run_dir.join("recording.mcap");
    let rec = super::record::McapHandle::create(
        &recording,
        &env,
        cfg,
        mpcrl_recordings::RecorderOptions::default(),
        Some(RECORDED_TRAINING_ENVS),
    )?;
    env.add_hook(Box::new(rec.hook()));
    if let Some(sink) = rerun {
        env.add_hook(Box::new(sink.hook()));
    }
    Ok(TrainingRun {
        env,
        run_dir,
        recording,
        rec,
    })
}

/// Logs a finished iteration at env step `step`: its metrics, and a checkpoint event when the
/// iteration saved one, to the rerun sink (which reports its own failures once) and to the
/// recording (`None` once it failed). The error is the recording's.
pub(crate) fn log_training_iteration(
    rec: Option<&super::record::McapHandle>,
    rerun: Option<&mpcrl_app::rerun_sink::RerunSink>,
    r: &train::IterationReport<'_>,
    step: u64,
    save_every: u32,
) -> anyhow::Result<()> {
    let metrics = iteration_metrics(r.metrics);
    let checkpoint = r.iteration.is_multiple_of(save_every.max(1)).then(|| {
        r.run_dir
            .join(mpcrl_learn::rl::checkpoint::checkpoint_file_name(
                r.iteration,
            ))
    });
    if let Some(sink) = rerun {
        sink.log_iteration(step, &metrics);
        if let Some(ck) = &checkpoint {
            sink.log_event(step, &format!("checkpoint {}", ck.display()));
        }
    }
    let Some(rec) = rec else { return Ok(()) };
    rec.check()?;
    rec.log_iteration(step, &metrics)?;
    if let Some(ck) = &checkpoint {
        rec.log_event(
            step,
            &mpcrl_recordings::Event::checkpoint(&ck.display().to_string()),
        )?;
    }
    Ok(())
}

/// The recording's view of one iteration's metrics.
pub(crate) fn iteration_metrics(
    m: &mpcrl_learn::rl::runner::IterationMetrics,
) -> mpcrl_recordings::IterationMetrics {
    let u = &m.update;
    let mut extra: Vec<mpcrl_recordings::Scalar> = vec![
        mpcrl_recordings::Scalar {
            name: "steps_per_sec".into(),
            value: m.steps_per_sec,
        },
        mpcrl_recordings::Scalar {
            name: "mean_step_reward".into(),
            value: m.mean_step_reward,
        },
        mpcrl_recordings::Scalar {
            name: "action_std".into(),
            value: f64::from(m.mean_action_std),
        },
    ];
    extra.extend(
        m.env_log
            .iter()
            .map(|(name, value)| mpcrl_recordings::Scalar {
                name: name.clone(),
                value: *value,
            }),
    );
    mpcrl_recordings::IterationMetrics {
        iteration: u64::from(m.iteration),
        env_steps: m.total_env_steps,
        mean_episode_return: m.mean_episode_reward.unwrap_or(f64::NAN),
        mean_episode_length: m.mean_episode_length.unwrap_or(f64::NAN),
        policy_loss: f64::from(u.surrogate_loss),
        value_loss: f64::from(u.value_loss),
        entropy: f64::from(u.entropy),
        approx_kl: f64::from(u.kl),
        learning_rate: f64::from(u.learning_rate),
        extra,
    }
}

/// Arguments of `mpcrl play`.
#[derive(Debug, Args)]
#[command(
    after_help = "Own flags: --checkpoint PATH (required), --steps N (default 500), --rerun [ADDR], \
--rerun-save FILE.rrd, --rerun-max-envs N (default 4). Everything else is a dotted override (e.g. \
--env.scene.num-envs 4)."
)]
pub struct PlayArgs {
    /// Registered task.
    pub task: String,
    /// `--checkpoint PATH`, `--steps N` and dotted overrides.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

fn checkpoint_flag(own: &[(String, Option<String>)]) -> anyhow::Result<PathBuf> {
    match flag(own, "checkpoint") {
        Some(c) => Ok(PathBuf::from(c)),
        None => bail!("`--checkpoint PATH` is required (a model_<i>.pt from a run directory)"),
    }
}

fn steps_flag(own: &[(String, Option<String>)], default: u32) -> anyhow::Result<u32> {
    match flag(own, "steps") {
        Some(s) => s
            .parse()
            .with_context(|| format!("--steps {s}: expected a whole number of policy steps")),
        None => Ok(default),
    }
}

impl PlayArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let names = [&["checkpoint", "steps"][..], &RERUN_FLAGS[..]].concat();
        let (own, overrides) = split_flags_opt(&self.rest, &names, &[], &RERUN_OPTIONAL)?;
        let ck = checkpoint_flag(&own)?;
        let steps = steps_flag(&own, 500)?;
        let cfg = train::config_for_checkpoint(&self.task, &ck, &overrides)?;
        let r = match rerun_sink(&own, &cfg.task)? {
            None => train::play(&cfg, &ck, steps)?,
            Some(sink) => {
                let r = train::play_with_hooks(&cfg, &ck, steps, vec![Box::new(sink.hook())])?;
                match sink.finish() {
                    Ok(()) => eprintln!("rerun: {}", sink.target()),
                    Err(e) => eprintln!("rerun: incomplete ({e})"),
                }
                r
            }
        };
        println!("| metric | value |");
        println!("|---|---|");
        println!("| task | {} |", cfg.task);
        println!("| envs × steps | {} × {} |", r.num_envs, r.steps);
        println!("| mean step reward | {:.4} |", r.mean_step_reward);
        println!("| falls | {} |", r.falls);
        println!("| time-outs | {} |", r.timeouts);
        println!("| RMSE vx [m/s] | {:.4} |", r.rmse[0]);
        println!("| RMSE vy [m/s] | {:.4} |", r.rmse[1]);
        println!("| RMSE wz [rad/s] | {:.4} |", r.rmse[2]);
        println!("| track_lin_vel | {:.4} |", r.tracking[0]);
        println!("| track_ang_vel | {:.4} |", r.tracking[1]);
        Ok(ExitCode::SUCCESS)
    }
}

/// Arguments of `mpcrl eval`.
#[derive(Debug, Args)]
#[command(
    after_help = "Own flags: --checkpoint PATH (required), --protocol velocity-rmse|velocity-sweep|push-recovery (required), \
--format markdown|csv (default markdown), --steps N (velocity-rmse, default 1000 = 20 s; velocity-sweep, default 500 per command), \
--points N (velocity-sweep: commands per axis over its training range, default 5), \
--max-force N and --force-step N (push-recovery, default 500 and 25), --push-secs S (default 0.2). \
Everything else is a dotted override."
)]
pub struct EvalArgs {
    /// Registered task.
    pub task: String,
    /// Own flags and dotted overrides.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub rest: Vec<String>,
}

impl EvalArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        let (own, overrides) = split_flags(
            &self.rest,
            &[
                "checkpoint",
                "protocol",
                "format",
                "steps",
                "max-force",
                "force-step",
                "push-secs",
                "points",
            ],
            &[],
        )?;
        let ck = checkpoint_flag(&own)?;
        let csv = match flag(&own, "format").as_deref() {
            None | Some("markdown") | Some("md") => false,
            Some("csv") => true,
            Some(f) => bail!("--format {f}: expected markdown or csv"),
        };
        let cfg = train::config_for_checkpoint(&self.task, &ck, &overrides)?;
        let num = |name: &str, default: f32| -> anyhow::Result<f32> {
            match flag(&own, name) {
                Some(v) => v
                    .parse()
                    .with_context(|| format!("--{name} {v}: expected a number")),
                None => Ok(default),
            }
        };
        match flag(&own, "protocol").as_deref() {
            Some("velocity-rmse") => {
                let rows = train::eval_velocity_rmse(&cfg, &ck, steps_flag(&own, 1000)?)?;
                if csv {
                    println!("distribution,rmse_vx_m_s,rmse_vy_m_s,rmse_wz_rad_s,falls,episodes");
                    for r in &rows {
                        println!(
                            "{},{:.5},{:.5},{:.5},{},{}",
                            r.distribution, r.rmse[0], r.rmse[1], r.rmse[2], r.falls, r.episodes
                        );
                    }
                } else {
                    println!(
                        "| commands | RMSE vx [m/s] | RMSE vy [m/s] | RMSE ωz [rad/s] | falls | episodes |"
                    );
                    println!("|---|---|---|---|---|---|");
                    for r in &rows {
                        println!(
                            "| {} | {:.4} | {:.4} | {:.4} | {} | {} |",
                            r.distribution, r.rmse[0], r.rmse[1], r.rmse[2], r.falls, r.episodes
                        );
                    }
                }
            }
            Some("push-recovery") => {
                let max = num("max-force", 500.0)?;
                let step = num("force-step", 25.0)?;
                if !(step > 0.0 && max >= step) {
                    bail!("--force-step {step} / --max-force {max}: expected 0 < step ≤ max");
                }
                let mags: Vec<f32> = (1..=((max / step).floor() as u32))
                    .map(|k| k as f32 * step)
                    .collect();
                let rows = train::eval_push_recovery(&cfg, &ck, &mags, num("push-secs", 0.2)?)?;
                if csv {
                    println!("direction_deg,largest_survived_n");
                    for r in &rows {
                        println!("{},{}", r.direction_deg, r.largest_survived_n);
                    }
                } else {
                    println!("| direction | largest survived push [N] |");
                    println!("|---|---|");
                    for r in &rows {
                        println!("| {}° | {} |", r.direction_deg, r.largest_survived_n);
                    }
                }
            }
            Some("velocity-sweep") => {
                let points = match flag(&own, "points") {
                    Some(v) => v
                        .parse::<usize>()
                        .ok()
                        .filter(|p| *p >= 2)
                        .with_context(|| format!("--points {v}: expected an integer ≥ 2"))?,
                    None => 5,
                };
                let rows = train::eval_velocity_sweep(&cfg, &ck, steps_flag(&own, 500)?, points)?;
                let axis = ["vx", "vy", "wz"];
                if csv {
                    println!(
                        "axis,command,mean_vx_m_s,mean_vy_m_s,mean_wz_rad_s,rmse_vx_m_s,rmse_vy_m_s,rmse_wz_rad_s,falls,episodes"
                    );
                } else {
                    println!(
                        "| axis | command | mean vx [m/s] | mean vy [m/s] | mean ωz [rad/s] | RMSE vx | RMSE vy | RMSE ωz | falls | episodes |"
                    );
                    println!("|---|---|---|---|---|---|---|---|---|---|");
                }
                for r in &rows {
                    let mut cells = vec![
                        axis[r.axis].to_string(),
                        format!("{:+.3}", r.command[r.axis]),
                    ];
                    cells.extend(r.mean_response.iter().map(|m| format!("{m:+.4}")));
                    cells.extend(r.rmse.iter().map(|e| format!("{e:.4}")));
                    cells.extend([r.falls.to_string(), r.episodes.to_string()]);
                    if csv {
                        println!("{}", cells.join(","));
                    } else {
                        println!("| {} |", cells.join(" | "));
                    }
                }
            }
            Some(p) => {
                bail!("--protocol {p}: expected velocity-rmse, velocity-sweep or push-recovery")
            }
            None => bail!("`--protocol velocity-rmse|velocity-sweep|push-recovery` is required"),
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Arguments of `mpcrl export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The checkpoint (`model_<i>.pt`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Where to write the actor as ONNX.
    #[arg(long)]
    pub onnx: PathBuf,
}

impl ExportArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        train::export_onnx(&self.checkpoint, &self.onnx)?;
        println!("wrote {}", self.onnx.display());
        // A policy trained with a gait feedforward outputs the residual around it.
        let beside = self.checkpoint.parent().map(|d| d.join("config.toml"));
        if let Some(text) = beside.and_then(|p| std::fs::read_to_string(p).ok()) {
            if let Ok(cfg) = mpcrl_learn::env::tasks::from_toml_str(&text, "config.toml") {
                if cfg.env.actions.joint_pos.gait_feedforward.enabled {
                    println!(
                        "note: trained with env.actions.joint_pos.gait_feedforward: the actor \
                         outputs the residual; joint targets are q0 + scale * action + ff(phase, \
                         command) (learn/README.md, \"Gait feedforward\")"
                    );
                }
            }
        }
        Ok(ExitCode::SUCCESS)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(text: &str) -> Vec<String> {
        text.split_whitespace().map(str::to_string).collect()
    }

    #[test]
    fn rerun_takes_an_optional_address_and_leaves_overrides_alone() {
        let names = [&["runs-dir"][..], &RERUN_FLAGS[..]].concat();
        let split = |t: &str| {
            split_flags_opt(&args(t), &names, &["no-progress"], &RERUN_OPTIONAL).expect("split")
        };
        let (own, rest) = split("--rerun --env.scene.num-envs 2 --no-progress");
        assert_eq!(
            own,
            vec![("rerun".into(), None), ("no-progress".into(), None)]
        );
        assert_eq!(rest, args("--env.scene.num-envs 2"));
        let (own, rest) = split("--rerun rerun+http://127.0.0.1:9877/proxy --seed 3");
        assert_eq!(
            flag(&own, "rerun").as_deref(),
            Some("rerun+http://127.0.0.1:9877/proxy")
        );
        assert_eq!(rest, args("--seed 3"));
        let (own, _) =
            split("--rerun=rerun+http://127.0.0.1:1/proxy --rerun-save x.rrd --rerun-max-envs 2");
        assert_eq!(
            flag(&own, "rerun").as_deref(),
            Some("rerun+http://127.0.0.1:1/proxy")
        );
        assert_eq!(flag(&own, "rerun-save").as_deref(), Some("x.rrd"));
        assert_eq!(flag(&own, "rerun-max-envs").as_deref(), Some("2"));
        // A trailing bare flag has no value.
        let (own, rest) = split("--seed 1 --rerun");
        assert_eq!(own, vec![("rerun".into(), None)]);
        assert_eq!(rest, args("--seed 1"));
        assert!(split_flags_opt(&args("--rerun-save"), &names, &[], &RERUN_OPTIONAL).is_err());
    }
}
