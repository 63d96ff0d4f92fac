//! `mpcrl gui` and `mpcrl render`: thin shells over `mpcrl_app::gui` and `mpcrl_app::render`.
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;

/// `mpcrl gui [<task>]`.
#[derive(Debug, Args)]
pub struct GuiArgs {
    /// Task to open: a learn task (`MPC-Guided-Locomotion-Biped`, `Locomotion-Biped`, `…-Themis`,
    /// with its MPC plans), a PD-held robot (`biped-stand`, `themis-stand`) or the pendulum
    /// demo `stand`.
    #[arg(default_value = "MPC-Guided-Locomotion-Biped")]
    pub task: String,
    /// Number of envs.
    #[arg(long, default_value_t = 16)]
    pub envs: u32,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Policy checkpoint (`model_<i>.pt`) driving a learn task; without it the robot gets zero
    /// actions (default pose under PD) while the MPC keeps planning.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Train while watching (not wired in yet; refused with a message).
    #[arg(long)]
    pub train: bool,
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
    /// Redraw rate while the session runs (frames/s).
    #[arg(long, default_value_t = 30.0)]
    pub max_fps: f64,
    /// Replay a recording (`run.mcap` from `mpcrl record` or `runs/<exp>/<time>/recording.mcap`)
    /// instead of running a task: timeline scrubber, the same viewport, overlays and inspector.
    #[arg(long, value_name = "RUN.MCAP")]
    pub replay: Option<PathBuf>,
}

impl GuiArgs {
    pub fn run(self) -> anyhow::Result<ExitCode> {
        if let Some(path) = &self.replay {
            mpcrl_app::gui::replay_view::run_replay_native(path, self.quit_after_secs)
                .context("mpcrl gui --replay")?;
            return Ok(ExitCode::SUCCESS);
        }
        if self.train {
            anyhow::bail!(
                "`mpcrl gui --train` (training while watching) is not wired in yet: train with `mpcrl train {}`, then watch with `mpcrl gui {} --checkpoint <run>/model_<i>.pt`",
                self.task,
                self.task
            );
        }
        let options = mpcrl_app::gui::GuiOptions {
            task: self.task,
            num_envs: self.envs,
            seed: self.seed,
            start_running: self.run,
            quit_after_secs: self.quit_after_secs,
            free_run: self.free_run,
            no_window: self.no_window,
            max_fps: self.max_fps,
            checkpoint: self.checkpoint,
        };
        let report = mpcrl_app::gui::run_native(options).context("mpcrl gui")?;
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
    #[arg(long, value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
}

fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("expected WIDTHxHEIGHT in pixels, e.g. 640x360, got `{text}`");
    let (w, h) = text.split_once('x').ok_or_else(bad)?;
    let (w, h) = (
        w.trim().parse::<u32>().map_err(|_| bad())?,
        h.trim().parse::<u32>().map_err(|_| bad())?,
    );
    if !(16..=4096).contains(&w) || !(16..=4096).contains(&h) {
        return Err(format!(
            "frame size {w}x{h} outside 16..=4096 pixels per side"
        ));
    }
    Ok((w, h))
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
