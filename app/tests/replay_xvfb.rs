//! The real `mpcrl gui --replay run.mcap` under Xvfb: the window opens on a recording made by
//! `mpcrl record`, a screenshot (ImageMagick `import`) is not blank and is kept as an artefact
//! (`target/tmp/replay_xvfb.png`), and the window closes cleanly after `--quit-after-secs`.
//! Skips with a message when Xvfb or `import` is missing, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1`.
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn installed(tool: &str) -> bool {
    Command::new("sh")
        .arg("-c")
        .arg(format!("command -v {tool}"))
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn replay_window_opens_under_xvfb() {
    if !installed("Xvfb") || !installed("import") {
        assert!(
            std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1"),
            "Xvfb and ImageMagick are required"
        );
        eprintln!("skipping: Xvfb or ImageMagick `import` not installed");
        return;
    }
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let file = tmp.join(format!("replay-xvfb-{}.mcap", std::process::id()));
    let rec = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["record", "MPC-Guided-Locomotion-Biped", "--seed", "2"])
        .args(["--steps", "30", "-o"])
        .arg(&file)
        .args(["--env.scene.num-envs", "4"])
        .output()
        .expect("run mpcrl record");
    assert!(
        rec.status.success(),
        "{}",
        String::from_utf8_lossy(&rec.stderr)
    );

    // A display number apart from the workbench smoke test's (100 + pid % 400).
    let display = format!(":{}", 600 + std::process::id() % 300);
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
    let shot_path = tmp.join("replay_xvfb.png");
    let _ = std::fs::remove_file(&shot_path);
    let gui = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(["gui", "--replay"])
        .arg(&file)
        .args(["--quit-after-secs", "7"])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mpcrl gui --replay");
    std::thread::sleep(Duration::from_secs(4));
    let shot = Command::new("import")
        .args(["-window", "root"])
        .arg(&shot_path)
        .env("DISPLAY", &display)
        .status();
    let gui_out = gui.wait_with_output().expect("gui exits");
    let _ = xvfb.kill();
    let _ = xvfb.wait();
    let _ = std::fs::remove_file(&file);
    assert!(
        gui_out.status.success(),
        "mpcrl gui --replay failed: {}",
        String::from_utf8_lossy(&gui_out.stderr)
    );
    assert!(shot.is_ok_and(|s| s.success()), "import failed");
    let image = image::open(&shot_path).expect("screenshot").to_rgba8();
    let colours: std::collections::HashSet<[u8; 4]> =
        image.pixels().step_by(11).map(|p| p.0).collect();
    assert!(
        colours.len() > 50,
        "screenshot {} looks blank ({} colours)",
        shot_path.display(),
        colours.len()
    );
}
