//! `mpcrl gui <task> --train` with its window under Xvfb: the window opens, training runs to
//! `--exit-after-iterations`, the window closes by itself, the run directory is complete and a
//! screenshot of the training workbench is saved as a test artefact
//! (`target/tmp/gui_xvfb_train.png`). Skips with a message when Xvfb or ImageMagick's `import`
//! is missing, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI installs both).

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn have(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn gui_train_runs_under_xvfb_and_closes_when_the_run_ends() {
    if !have("Xvfb") || !have("import") {
        assert!(
            std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1"),
            "Xvfb and ImageMagick are required"
        );
        eprintln!("skipping: Xvfb or ImageMagick `import` not installed");
        return;
    }
    let display = format!(":{}", 500 + std::process::id() % 400);
    let mut xvfb = Command::new("Xvfb")
        .args([
            display.as_str(),
            "-screen",
            "0",
            "1440x900x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    let socket = PathBuf::from(format!("/tmp/.X11-unix/X{}", &display[1..]));
    let deadline = Instant::now() + Duration::from_secs(10);
    while !socket.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let runs = tmp.join("gui_xvfb_train_runs");
    let _ = std::fs::remove_dir_all(&runs);
    let shot_path = tmp.join("gui_xvfb_train.png");
    let _ = std::fs::remove_file(&shot_path);
    // 4 envs × 16 steps per iteration, 20 iterations: a few seconds of training with the window.
    let gui = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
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
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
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
        let shot = Command::new("import")
            .args(["-window", "root", probe.to_str().expect("utf-8 path")])
            .env("DISPLAY", &display)
            .status();
        if shot.is_ok_and(|s| s.success()) {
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
    let _ = xvfb.kill();
    let _ = xvfb.wait();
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

/// Distinct colours on a 9-pixel grid (a blank root window has one).
fn colours(image: &image::RgbaImage) -> usize {
    let mut seen = std::collections::HashSet::new();
    for y in (0..image.height()).step_by(9) {
        for x in (0..image.width()).step_by(9) {
            seen.insert(image.get_pixel(x, y).0);
        }
    }
    seen.len()
}
