//! Headless rendering of a task to PNG frames, and the viewport frame-rate benchmark.

use std::path::PathBuf;
use std::time::Instant;

use super::RenderError;
use super::frame_scene::{ViewOptions, overview_camera, scene_from_frame};
use super::gpu::{Renderer, write_png};
use crate::session::{Session, SessionCommand, SessionError, build_env};

/// What `mpcrl render` does.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineRender {
    /// Task name (see [`crate::session::TASKS`]).
    pub task: String,
    /// Output folder for `frame_00000.png`, …; `None` renders without writing (benchmark).
    pub out_dir: Option<PathBuf>,
    /// Frames to write.
    pub frames: u32,
    /// Control steps between frames.
    pub steps_per_frame: u32,
    /// Image size.
    pub width_px: u32,
    /// Image size.
    pub height_px: u32,
    /// Env count.
    pub num_envs: u32,
    /// Seed.
    pub seed: u64,
    /// Draw every env (true) or the first one only, followed.
    pub all_envs: bool,
}

/// What a run measured.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineReport {
    /// Adapter used.
    pub adapter: String,
    /// Files written.
    pub written: Vec<PathBuf>,
    /// Mesh instances per frame (last frame).
    pub instances: u32,
    /// Line segments per frame (last frame).
    pub lines: u32,
    /// Median seconds to build the scene from a frame.
    pub median_scene_secs: f64,
    /// Median seconds of render + GPU completion (what the GUI viewport pays).
    pub median_render_secs: f64,
    /// Median seconds of render + read-back to CPU (what PNG output pays).
    pub median_readback_secs: f64,
}

/// Errors of an offline render.
#[derive(Debug, thiserror::Error)]
pub enum OfflineError {
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The task could not be built.
    #[error(transparent)]
    Session(#[from] SessionError),
    /// The output folder could not be created.
    #[error("render: cannot create output folder {path}: {reason}")]
    OutDir {
        /// The folder.
        path: String,
        /// The OS message.
        reason: String,
    },
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Run the task's session with perturbations, rendering a frame every `steps_per_frame` steps.
pub fn render_offline(job: &OfflineRender) -> Result<OfflineReport, OfflineError> {
    let env = build_env(&job.task, job.num_envs, job.seed)?;
    let mut session = Session::new(env, job.seed);
    session.submit(SessionCommand::SetPaused(false));
    let mut renderer = Renderer::headless()?;
    if let Some(dir) = &job.out_dir {
        std::fs::create_dir_all(dir).map_err(|e| OfflineError::OutDir {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
    }
    let options = ViewOptions {
        all_envs: job.all_envs,
        follow: !job.all_envs,
        ..ViewOptions::default()
    };
    let camera = if job.all_envs {
        overview_camera(job.num_envs, options.env_spacing_m)
    } else {
        super::OrbitCamera::default()
    };
    let (mut scene_t, mut render_t, mut readback_t) = (Vec::new(), Vec::new(), Vec::new());
    let mut written = Vec::new();
    for i in 0..job.frames {
        for _ in 0..job.steps_per_frame.max(1) {
            session.tick();
        }
        let frame = session.frame();
        let t0 = Instant::now();
        let scene = scene_from_frame(&frame, &camera, &options);
        let t1 = Instant::now();
        renderer.render(&scene, job.width_px, job.height_px)?;
        renderer.wait_idle()?;
        let t2 = Instant::now();
        let image = renderer.read_back()?;
        let t3 = Instant::now();
        scene_t.push((t1 - t0).as_secs_f64());
        render_t.push((t2 - t1).as_secs_f64());
        readback_t.push((t3 - t1).as_secs_f64());
        if let Some(dir) = &job.out_dir {
            let path = dir.join(format!("frame_{i:05}.png"));
            write_png(&image, &path)?;
            written.push(path);
        }
    }
    let stats = renderer.last_stats();
    Ok(OfflineReport {
        adapter: renderer.adapter_summary().to_owned(),
        written,
        instances: stats.instances,
        lines: stats.lines,
        median_scene_secs: median(scene_t),
        median_render_secs: median(render_t),
        median_readback_secs: median(readback_t),
    })
}
