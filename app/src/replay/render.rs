//! `mpcrl render run.mcap --out frames/`: PNGs of a recorded run with the live overlays.

use std::path::PathBuf;

use super::{Replay, ReplayError};
use crate::render::{
    RenderError, Renderer, ViewOptions, overview_camera, scene_from_frame, write_png,
};

/// What `mpcrl render run.mcap` does.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderReplay {
    /// The recording.
    pub recording: PathBuf,
    /// Output folder for `frame_00000.png`, …
    pub out_dir: PathBuf,
    /// Render every `every`-th recorded step (default 1: all of them), starting with the first.
    pub every: usize,
    /// Env whose plan overlays are drawn (clamped to the recorded envs).
    pub env: u32,
    /// Image width.
    pub width_px: u32,
    /// Image height.
    pub height_px: u32,
}

/// What a replay render wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderReplayReport {
    /// Adapter used.
    pub adapter: String,
    /// Files written, in step order.
    pub written: Vec<PathBuf>,
    /// The control step of each file.
    pub steps: Vec<u64>,
    /// What the recording could not provide.
    pub warnings: Vec<String>,
}

/// Why a replay render failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderReplayError {
    /// The recording could not be replayed.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The output folder could not be created.
    #[error("render: cannot create output folder {path}: {reason}")]
    OutDir {
        /// The folder.
        path: String,
        /// The OS message.
        reason: String,
    },
}

/// The scene options and camera a replay render uses (the grid of all envs, as `mpcrl record
/// --render` and the GUI's overview).
pub fn replay_view(replay: &Replay) -> (ViewOptions, crate::render::OrbitCamera) {
    let options = ViewOptions {
        all_envs: true,
        follow: false,
        ..ViewOptions::default()
    };
    let camera = overview_camera(replay.num_envs(), options.env_spacing_m);
    (options, camera)
}

/// Renders the recorded steps `0, every, 2·every, …` of `job.recording` to PNGs.
pub fn render_replay(job: &RenderReplay) -> Result<RenderReplayReport, RenderReplayError> {
    let replay = Replay::open(&job.recording)?;
    render_replay_of(&replay, job)
}

/// As [`render_replay`], for an already opened replay.
pub fn render_replay_of(
    replay: &Replay,
    job: &RenderReplay,
) -> Result<RenderReplayReport, RenderReplayError> {
    std::fs::create_dir_all(&job.out_dir).map_err(|e| RenderReplayError::OutDir {
        path: job.out_dir.display().to_string(),
        reason: e.to_string(),
    })?;
    let mut renderer = Renderer::headless()?;
    let (options, camera) = replay_view(replay);
    let mut written = Vec::new();
    let mut steps = Vec::new();
    for (i, index) in (0..replay.len()).step_by(job.every.max(1)).enumerate() {
        let frame = replay.frame_at(index, job.env)?;
        let scene = scene_from_frame(&frame, &camera, &options);
        renderer.render(&scene, job.width_px, job.height_px)?;
        let image = renderer.read_back()?;
        let path = job.out_dir.join(format!("frame_{i:05}.png"));
        write_png(&image, &path)?;
        written.push(path);
        steps.push(frame.step);
    }
    Ok(RenderReplayReport {
        adapter: renderer.adapter_summary().to_owned(),
        written,
        steps,
        warnings: replay.warnings().to_vec(),
    })
}
