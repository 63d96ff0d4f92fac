//! `mpcrl gui <task> --train` with its window under Xvfb: the window opens, training runs to
//! `--exit-after-iterations`, the window closes by itself, the run directory is complete and a
//! screenshot of the training workbench is saved as a test artefact
//! (`target/tmp/gui_xvfb_train.png`). Skips with a message when Xvfb or ImageMagick's `import`
//! is missing, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI installs both).

mod common;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use common::xvfb::{Xvfb, colours, tools_or_skip};

#[test]
fn gui_train_runs_under_xvfb_and_closes_when_the_run_ends() {
    if !tools_or_skip("ui_xvfb_train") {
        return;
    }
    let x = Xvfb::start(500);
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let runs = tmp.join("gui_xvfb_train_runs");
    let _ = std::fs::remove_dir_all(&runs);
    let shot_path = tmp.join("gui_xvfb_train.png");
    let _ = std::fs::remove_file(&shot_path);
    // 4 envs × 16 steps per iteration, 20 iterations: a few seconds of training with the window.
    let gui = x
        .mpcrl()
        .args([
            "gui",
            "MPC-Guided-Locomotion-Biped",
            "--train",
            "--exit-after-iterations",
            "20",
            "--max-fps",
            "4",
            "--runs-dir",
        ])
        .arg(&runs)
        .args([
            "--env.scene.num-envs",
            "4",
            "--agent.num-steps-per-env",
            "16",
            "--agent.save-interval",
            "10",
        ])
        .spawn()
        .expect("start mpcrl gui --train");
    // Screenshots while it trains (the window closes itself when the run ends); keep the
    // last one that shows the workbench. Bound the wait.
    let started = Instant::now();
    let mut gui = gui;
    let mut drawn_colours = 0;
    let probe = tmp.join("gui_xvfb_train_probe.png");
    let status = loop {
        if let Some(s) = gui.try_wait().expect("poll gui") {
            break s;
        }
        if x.screenshot(&probe) {
            if let Ok(img) = image::open(&probe) {
                let n = colours(&img.to_rgba8());
                if n > drawn_colours {
                    drawn_colours = n;
                    let _ = std::fs::copy(&probe, &shot_path);
                }
            }
        }
        if started.elapsed() > Duration::from_secs(240) {
            let _ = gui.kill();
            panic!("mpcrl gui --train did not close after its last iteration");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = gui.wait_with_output().expect("gui output");
    drop(x);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        status.success(),
        "mpcrl gui --train failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("iterations: 20"), "{stdout}");
    assert!(
        stdout.contains("env steps: 1280"),
        "20 × 4 envs × 16 steps: {stdout}"
    );
    assert!(stdout.contains("with the GUI open"), "{stdout}");
    assert!(stdout.contains("frames drawn"), "the window drew: {stdout}");
    let exp = runs.join("MPC-Guided-Locomotion-Biped");
    let run = std::fs::read_dir(&exp)
        .expect("experiment dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .next()
        .expect("a run directory");
    for f in [
        "config.toml",
        "metrics.csv",
        "model_10.pt",
        "model_20.pt",
        "recording.mcap",
    ] {
        assert!(run.join(f).is_file(), "{} lacks {f}", run.display());
    }
    assert!(
        drawn_colours > 50,
        "no screenshot showed the workbench while it trained ({drawn_colours} colours at most)"
    );
    eprintln!("screenshot saved to {}", shot_path.display());
}
