//! `mpcrl gui` and `mpcrl render`: thin shells over `mpcrl_app::gui` and `mpcrl_app::render`.
use std::path::PathBuf;
use std::process::ExitCode;

use std::sync::{Arc, Mutex};

use anyhow::Context;
use clap::Args;
use mpcrl_learn::env::manager_env::ManagerEnv as ManagerEnvT;
use mpcrl_learn::env::train::{IterationReport, TrainSummary};
use mpcrl_recordings::Event;

/// `mpcrl gui [<task>]`.
#[derive(Debug, Args)]
pub struct GuiArgs {
    /// Task to open: a learn task (`MPC-Guided-Locomotion-Biped`, `Locomotion-Biped`, `…-Themis`,
    /// with its MPC plans), a PD-held robot (`biped-stand`, `themis-stand`) or the pendulum
    /// demo `stand`.
    #[arg(default_value = "MPC-Guided-Locomotion-Biped")]
    pub task: String,
    /// Number of envs (default 16; with --train the preset's, as `mpcrl train`).
    #[arg(long)]
    pub envs: Option<u32>,
    /// Seed (default 0; with --train the preset's `agent.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Policy checkpoint (`model_<i>.pt`) driving a learn task; without it the robot gets zero
    /// actions (default pose under PD) while the MPC keeps planning.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Train while watching: the session owns a PPO trainer for the task and runs it as
    /// `mpcrl train` does (run directory under --runs-dir with config.toml, checkpoints,
    /// metrics.csv, curves and recording.mcap); starts running at max speed. With --checkpoint
    /// it resumes from that checkpoint (which must be of the same task).
    #[arg(long)]
    pub train: bool,
    /// Runs root of --train (default `runs`).
    #[arg(long, default_value = "runs")]
    pub runs_dir: PathBuf,
    /// With --train: stop training after K iterations (sets agent.max-iterations), close the
    /// window and print env steps/s (compare with `mpcrl train … --agent.max-iterations K`).
    #[arg(long)]
    pub exit_after_iterations: Option<u32>,
    /// Start running instead of paused.
    #[arg(long)]
    pub run: bool,
    /// Close the window after this many seconds (smoke tests).
    #[arg(long)]
    pub quit_after_secs: Option<f64>,
    /// Step as fast as possible instead of in real time, and print steps/s at exit.
    #[arg(long)]
    pub free_run: bool,
    /// Run the session without a window for --quit-after-secs (default 5 s): the headless
    /// baseline that --free-run with a window is compared against.
    #[arg(long)]
    pub no_window: bool,
    /// Passive redraw rate while the session runs (frames/s; default 30, with --train 0.25: on
    /// this CPU-only machine each window frame costs the trainer ≈ 0.23 s of CPU, see
    /// app/README.md). Input still redraws at once.
    #[arg(long)]
    pub max_fps: Option<f64>,
    /// Replay a recording (`run.mcap` from `mpcrl record` or `runs/<exp>/<time>/recording.mcap`)
    /// instead of running a task: timeline scrubber, the same viewport, overlays and inspector.
    #[arg(long, value_name = "RUN.MCAP")]
    pub replay: Option<PathBuf>,
    /// The rerun sink flags (learn tasks): the same entity tree as `mpcrl train/play/record
    /// --rerun`; with --train also the training curves and edits.
    #[command(flatten)]
    pub rerun: super::record::RerunArgs,
    /// With --train: dotted config overrides, as `mpcrl train` takes them, after the task
    /// (`mpcrl gui <task> --train --env.scene.num-envs 64 --agent.save-interval 10`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub overrides: Vec<String>,
}

impl GuiArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        if let Some(path) = &self.replay {
            mpcrl_app::gui::replay_view::run_replay_native(path, self.quit_after_secs)
                .context("mpcrl gui --replay")?;
            return Ok(ExitCode::SUCCESS);
        }
        if self.train {
            return self.run_train();
        }
        if self.exit_after_iterations.is_some() || !self.overrides.is_empty() {
            anyhow::bail!(
                "--exit-after-iterations and dotted overrides ({}) apply to `mpcrl gui <task> --train` only",
                self.overrides.join(" ")
            );
        }
        let rerun = self.rerun.options(&self.task)?;
        let sink = rerun.as_ref().map(mpcrl_app::rerun_sink::RerunSink::open);
        let num_envs = self.envs.unwrap_or(16);
        let seed = self.seed.unwrap_or(0);
        let env: Option<Box<dyn mpcrl_app::session::SessionEnv>> = match &sink {
            None => None,
            Some(sink) => {
                if mpcrl_learn::env::tasks::canonical_task_name(&self.task).is_none() {
                    anyhow::bail!(
                        "--rerun/--rerun-save need a learn task (got `{}`: the app's demo envs have no step hooks)",
                        self.task
                    );
                }
                let mut env = mpcrl_app::session::LearnTaskEnv::new(
                    &self.task,
                    num_envs,
                    seed,
                    self.checkpoint.as_deref(),
                )
                .context("mpcrl gui")?;
                env.add_hook(Box::new(sink.hook()));
                Some(Box::new(env))
            }
        };
        let options = mpcrl_app::gui::GuiOptions {
            task: self.task,
            num_envs,
            seed,
            start_running: self.run,
            quit_after_secs: self.quit_after_secs,
            free_run: self.free_run,
            no_window: self.no_window,
            max_fps: self.max_fps.unwrap_or(mpcrl_app::gui::DEFAULT_MAX_FPS),
            checkpoint: self.checkpoint,
            exit_when_finished: false,
        };
        let report = match env {
            Some(env) => mpcrl_app::gui::run_native_with_env(options, env),
            None => mpcrl_app::gui::run_native(options),
        }
        .context("mpcrl gui")?;
        if let Some(sink) = &sink {
            match sink.finish() {
                Ok(()) => println!("rerun: {}", sink.target()),
                Err(e) => println!("rerun: incomplete ({e})"),
            }
        }
        let rate = if report.wall_secs > 0.0 {
            report.steps as f64 / report.wall_secs
        } else {
            0.0
        };
        println!(
            "session: {} control steps in {:.2} s ({rate:.0} steps/s)",
            report.steps, report.wall_secs
        );
        if report.ui_frames > 0 {
            println!(
                "gui: {} frames drawn ({:.1} frames/s), {:.1} ms per frame in the app's UI code",
                report.ui_frames,
                report.ui_frames as f64 / report.wall_secs.max(1e-9),
                report.ui_busy_secs * 1e3 / report.ui_frames as f64
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

impl GuiArgs {
    /// `mpcrl gui <task> --train`: the run directory and recording exactly as `mpcrl train`
    /// makes them, a [`TrainTaskEnv`](mpcrl_app::session::TrainTaskEnv) in the session.
    fn run_train(self) -> anyhow::Result<ExitCode> {
        use mpcrl_app::session::{TrainSetup, TrainTaskEnv, resolve_train_config};
        misplaced_gui_flag(&self.overrides)?;
        let mut overrides = self.overrides.clone();
        if let Some(k) = self.exit_after_iterations {
            overrides.extend(["--agent.max-iterations".to_string(), k.to_string()]);
        }
        let cfg = resolve_train_config(
            &self.task,
            self.envs,
            self.seed,
            self.checkpoint.as_deref(),
            &overrides,
        )
        .context("mpcrl gui --train")?;
        eprintln!(
            "training {} on {} envs × {} steps, {} iterations max, while watching",
            cfg.task, cfg.env.scene.num_envs, cfg.agent.num_steps_per_env, cfg.agent.max_iterations
        );
        let rerun = self.rerun.options(&cfg.task)?;
        let sink = rerun.as_ref().map(mpcrl_app::rerun_sink::RerunSink::open);
        let super::learn::TrainingRun {
            env,
            run_dir,
            recording,
            rec,
        } = super::learn::start_training_run(&cfg, &self.runs_dir, sink.as_ref())?;
        let outcome = Arc::new(Mutex::new(None));
        let observer = McapObserver {
            rec: Some(rec),
            rerun: sink,
            recording: recording.display().to_string(),
            save_every: cfg.agent.save_interval.max(1),
            steps_per_iteration: (cfg.env.scene.num_envs * cfg.agent.num_steps_per_env) as u64,
            resumed_env_steps: None,
            error: None,
            outcome: Arc::clone(&outcome),
        };
        let setup = TrainSetup {
            cfg: cfg.clone(),
            env,
            runs_dir: self.runs_dir.clone(),
            run_dir: run_dir.clone(),
            observer: Box::new(observer),
        };
        let train_env = TrainTaskEnv::start(setup).context("mpcrl gui --train")?;
        let options = mpcrl_app::gui::GuiOptions {
            task: cfg.task.clone(),
            num_envs: u32::try_from(cfg.env.scene.num_envs).unwrap_or(u32::MAX),
            seed: cfg.agent.seed,
            // Training starts at once, as fast as it can ([ and ] set a paced speed).
            start_running: true,
            quit_after_secs: self.quit_after_secs,
            free_run: true,
            no_window: self.no_window,
            max_fps: self.max_fps.unwrap_or(TRAIN_DEFAULT_MAX_FPS),
            checkpoint: None,
            exit_when_finished: self.exit_after_iterations.is_some(),
        };
        let report = mpcrl_app::gui::run_native_with_env(options, Box::new(train_env))
            .context("mpcrl gui --train")?;
        let taken = outcome
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        match taken {
            Some(Ok(o)) => {
                let s = &o.summary;
                println!("recording: {}", o.recording);
                println!("run directory: {}", s.run_dir.display());
                println!("iterations: {}", s.iterations);
                println!("env steps: {}", s.total_env_steps);
                println!("wall time: {:.1} s", s.wall_secs);
                // Steps of this run only (a resumed run's total includes the earlier ones).
                let steps = s.total_env_steps.saturating_sub(o.resumed_env_steps);
                println!(
                    "training: {:.1} env steps/s with the GUI {}",
                    steps as f64 / s.wall_secs.max(1e-9),
                    if self.no_window {
                        "closed (--no-window)"
                    } else {
                        "open"
                    }
                );
                println!("last checkpoint: {}", s.last_checkpoint.display());
            }
            Some(Err(e)) => {
                anyhow::bail!("training failed: {e} (run directory {})", run_dir.display())
            }
            None => anyhow::bail!(
                "training did not report its end (run directory {})",
                run_dir.display()
            ),
        }
        if report.ui_frames > 0 {
            println!(
                "gui: {} frames drawn ({:.1} frames/s), {:.1} ms per frame in the app's UI code",
                report.ui_frames,
                report.ui_frames as f64 / report.wall_secs.max(1e-9),
                report.ui_busy_secs * 1e3 / report.ui_frames as f64
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// Passive redraw rate of `mpcrl gui --train` (frames/s): measured ratios in app/README.md.
const TRAIN_DEFAULT_MAX_FPS: f64 = 0.25;

/// What `mpcrl gui --train` prints at the end.
struct TrainOutcome {
    summary: TrainSummary,
    recording: String,
    /// Env steps of the checkpoint a resumed run started from (0 for a fresh run).
    resumed_env_steps: u64,
}

/// Writes what the trainer reports into the run's `recording.mcap` with the recorder `mpcrl
/// train` uses: iteration metrics, checkpoint events, and the session's live edits and pushes.
struct McapObserver {
    rec: Option<super::record::McapHandle>,
    /// The rerun sink of `--rerun`/`--rerun-save` (curves and events; steps come through its hook).
    rerun: Option<mpcrl_app::rerun_sink::RerunSink>,
    recording: String,
    save_every: u32,
    /// Env steps one iteration collects.
    steps_per_iteration: u64,
    /// Env steps before this run's first iteration (set at the first iteration).
    resumed_env_steps: Option<u64>,
    error: Option<String>,
    outcome: Arc<Mutex<Option<Result<TrainOutcome, String>>>>,
}

impl McapObserver {
    fn note(&mut self, r: anyhow::Result<()>) {
        if let (Err(e), None) = (r, &self.error) {
            tracing::warn!("recording stopped ({e:#}); training goes on");
            self.error = Some(format!("{e:#}"));
        }
    }
}

impl mpcrl_app::session::TrainObserver for McapObserver {
    fn on_iteration(&mut self, r: &IterationReport<'_>, env: &mut ManagerEnvT) {
        if self.resumed_env_steps.is_none() {
            self.resumed_env_steps = Some(
                r.metrics
                    .total_env_steps
                    .saturating_sub(self.steps_per_iteration),
            );
        }
        let rec = self.rec.as_ref().filter(|_| self.error.is_none());
        let logged = super::learn::log_training_iteration(
            rec,
            self.rerun.as_ref(),
            r,
            env.global_step(),
            self.save_every,
        );
        self.note(logged);
    }

    fn on_event(&mut self, global_step: u64, event: &Event) {
        if let Some(sink) = &self.rerun {
            sink.log_event(global_step, &event_text(event));
        }
        let Some(rec) = self.rec.as_ref().filter(|_| self.error.is_none()) else {
            return;
        };
        let logged = rec.log_event(global_step, event);
        self.note(logged);
    }

    fn on_finish(&mut self, summary: Result<&TrainSummary, &str>) {
        if let Some(sink) = self.rerun.take() {
            match sink.finish() {
                Ok(()) => eprintln!("rerun: {}", sink.target()),
                Err(e) => eprintln!("rerun: incomplete ({e})"),
            }
        }
        let recording = match (self.rec.take(), &self.error) {
            (Some(rec), None) => match rec.finish() {
                Ok(rs) => format!(
                    "{} ({} chunks, {} bytes)",
                    self.recording, rs.chunks, rs.file_bytes
                ),
                Err(e) => format!("{}: incomplete ({e:#})", self.recording),
            },
            (_, Some(e)) => format!("{}: incomplete ({e})", self.recording),
            (None, None) => self.recording.clone(),
        };
        let outcome = summary
            .map(|s| TrainOutcome {
                summary: s.clone(),
                recording,
                resumed_env_steps: self.resumed_env_steps.unwrap_or(0),
            })
            .map_err(str::to_string);
        *self
            .outcome
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(outcome);
    }
}

/// `mpcrl render <task> --out frames/`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Task to render (built-in: `stand`), or a recording (`run.mcap`) to render its recorded
    /// steps with the same overlays.
    #[arg(default_value = "stand")]
    pub task: String,
    /// Output folder for frame_00000.png, ... (required unless --bench).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Frames to render.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Control steps between frames.
    #[arg(long, default_value_t = 5)]
    pub steps_per_frame: u32,
    /// Image width.
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    /// Image height.
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// Number of envs.
    #[arg(long, default_value_t = 16)]
    pub envs: u32,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Draw only env 0 with a follow camera instead of the grid of all envs.
    #[arg(long)]
    pub single: bool,
    /// Benchmark the viewport: 64 envs at 1280x720 unless overridden, 120 frames, no PNGs
    /// unless --out is given; prints frames/s.
    #[arg(long)]
    pub bench: bool,
    /// Recordings: render every K-th recorded step (default 1 = all).
    #[arg(long, default_value_t = 1, value_name = "K")]
    pub every: usize,
    /// Recordings: the env whose MPC plan overlays are drawn.
    #[arg(long, default_value_t = 0)]
    pub env: u32,
    /// Image size `WIDTHxHEIGHT` in pixels (overrides --width/--height).
    #[arg(long, value_parser = super::record::parse_size)]
    pub size: Option<(u32, u32)>,
}

impl RenderArgs {
    /// `mpcrl render run.mcap --out frames/ [--every K] [--env i] [--size WxH]`.
    fn run_recording(self) -> anyhow::Result<ExitCode> {
        let Some(out_dir) = self.out else {
            anyhow::bail!("`mpcrl render {}` needs --out <folder>", self.task);
        };
        let job = mpcrl_app::replay::render::RenderReplay {
            recording: PathBuf::from(&self.task),
            out_dir,
            every: self.every.max(1),
            env: self.env,
            width_px: self.width,
            height_px: self.height,
        };
        let report = mpcrl_app::replay::render::render_replay(&job)
            .with_context(|| format!("mpcrl render {}", self.task))?;
        for w in &report.warnings {
            eprintln!("warning: {w}");
        }
        println!("adapter: {}", report.adapter);
        println!(
            "wrote {} PNGs ({}x{} px, steps {}..={}) to {}",
            report.written.len(),
            job.width_px,
            job.height_px,
            report.steps.first().copied().unwrap_or(0),
            report.steps.last().copied().unwrap_or(0),
            job.out_dir.display()
        );
        Ok(ExitCode::SUCCESS)
    }

    pub fn run(mut self) -> anyhow::Result<ExitCode> {
        if let Some((w, h)) = self.size {
            self.width = w;
            self.height = h;
        }
        if self.task.ends_with(".mcap") {
            return self.run_recording();
        }
        if self.out.is_none() && !self.bench {
            anyhow::bail!("`mpcrl render` needs --out <folder> (or --bench)");
        }
        let (envs, frames) = if self.bench {
            (
                if self.envs == 16 { 64 } else { self.envs },
                if self.frames == 10 { 120 } else { self.frames },
            )
        } else {
            (self.envs, self.frames)
        };
        let job = mpcrl_app::render::offline::OfflineRender {
            task: self.task,
            out_dir: self.out,
            frames,
            steps_per_frame: self.steps_per_frame,
            width_px: self.width,
            height_px: self.height,
            num_envs: envs,
            seed: self.seed,
            all_envs: !self.single,
        };
        let report = mpcrl_app::render::offline::render_offline(&job)?;
        println!("adapter: {}", report.adapter);
        println!(
            "{} envs, {}x{} px: {} mesh instances, {} line segments per frame",
            envs, job.width_px, job.height_px, report.instances, report.lines
        );
        if !report.written.is_empty() {
            println!(
                "wrote {} PNGs to {}",
                report.written.len(),
                job.out_dir
                    .as_deref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            );
        }
        if self.bench {
            let fps = |s: f64| if s > 0.0 { 1.0 / s } else { f64::INFINITY };
            let viewport = report.median_scene_secs + report.median_render_secs;
            println!(
                "median scene build: {:.2} ms",
                report.median_scene_secs * 1e3
            );
            println!(
                "median render (GPU done): {:.2} ms -> viewport {:.1} frames/s ({:.2}x the 30 frames/s target)",
                report.median_render_secs * 1e3,
                fps(viewport),
                fps(viewport) / 30.0
            );
            println!(
                "median render + read-back: {:.2} ms -> {:.1} frames/s to CPU",
                report.median_readback_secs * 1e3,
                fps(report.median_scene_secs + report.median_readback_secs)
            );
        }
        Ok(ExitCode::SUCCESS)
    }
}

/// The text of a recording event as the rerun sink's `events` log shows it
/// (`path old -> new` for an edit, as `mpcrl train --rerun` writes them).
fn event_text(e: &Event) -> String {
    use mpcrl_recordings::EventKind;
    match EventKind::try_from(e.kind).unwrap_or(EventKind::Unspecified) {
        EventKind::ParamEdit => format!("edit {} {} -> {}", e.name, e.previous_value, e.value),
        EventKind::Push => format!(
            "push {} envs {:?} force {:?} N",
            e.name, e.env_ids, e.vector
        ),
        EventKind::Reset => format!("reset envs {:?}", e.env_ids),
        EventKind::Checkpoint => format!("checkpoint {}", e.name),
        EventKind::NanDetected => format!("NaN at {} envs {:?}", e.name, e.env_ids),
        EventKind::Unspecified => format!("event {}", e.name),
    }
}

/// `mpcrl gui`'s own flags given after a dotted override are taken as overrides by the
/// trailing argument list; name the flag and the fix instead of a config-path error.
fn misplaced_gui_flag(overrides: &[String]) -> anyhow::Result<()> {
    // `--seed` is left out: the dotted overrides take it too (as `agent.seed`).
    const OWN: [&str; 13] = [
        "--envs",
        "--checkpoint",
        "--train",
        "--runs-dir",
        "--exit-after-iterations",
        "--run",
        "--quit-after-secs",
        "--free-run",
        "--no-window",
        "--max-fps",
        "--rerun",
        "--rerun-save",
        "--rerun-max-envs",
    ];
    for arg in overrides {
        let name = arg.split('=').next().unwrap_or(arg);
        if OWN.contains(&name) {
            anyhow::bail!(
                "`{name}` came after a dotted override ({}): put mpcrl gui's own flags before the \
                 dotted overrides, e.g. `mpcrl gui <task> --train {name} … --env.scene.num-envs 64`",
                overrides.first().map(String::as_str).unwrap_or("")
            );
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::misplaced_gui_flag;

    #[test]
    fn own_flags_after_overrides_are_named() {
        let args = |s: &str| s.split(' ').map(String::from).collect::<Vec<_>>();
        assert!(
            misplaced_gui_flag(&args("--env.scene.num-envs 64 --agent.max-iterations 3")).is_ok()
        );
        let e = misplaced_gui_flag(&args("--env.scene.num-envs 64 --exit-after-iterations 15"))
            .expect_err("misplaced flag");
        let msg = e.to_string();
        assert!(
            msg.contains(
                "`--exit-after-iterations` came after a dotted override (--env.scene.num-envs)"
            ),
            "{msg}"
        );
        assert!(misplaced_gui_flag(&args("--env.scene.num-envs 4 --rerun-save=x.rrd")).is_err());
    }
}
