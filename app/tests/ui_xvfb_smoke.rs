//! The real `mpcrl gui` binary under Xvfb for a few seconds, screenshot taken with ImageMagick's
//! `import` and saved as a test artefact. Skips with a message when Xvfb or `import` is missing,
//! unless `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI installs both).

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
fn gui_starts_under_xvfb_and_draws_the_workbench() {
    if !have("Xvfb") || !have("import") {
        assert!(
            std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1"),
            "Xvfb and ImageMagick are required"
        );
        eprintln!("skipping: Xvfb or ImageMagick `import` not installed");
        return;
    }
    let display = format!(":{}", 100 + std::process::id() % 400);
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
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui_xvfb.png");
    let _ = std::fs::remove_file(&out);
    let gui = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "gui",
            "MPC-Guided-Locomotion-Biped",
            "--envs",
            "4",
            "--run",
            "--quit-after-secs",
            "8",
        ])
        .env("DISPLAY", &display)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start mpcrl gui");
    std::thread::sleep(Duration::from_secs(5));
    let shot = Command::new("import")
        .args(["-window", "root", out.to_str().expect("utf-8 path")])
        .env("DISPLAY", &display)
        .status();
    let gui_out = gui.wait_with_output().expect("gui exits");
    let _ = xvfb.kill();
    let _ = xvfb.wait();
    assert!(
        gui_out.status.success(),
        "mpcrl gui failed: {}",
        String::from_utf8_lossy(&gui_out.stderr)
    );
    assert!(shot.is_ok_and(|s| s.success()), "import failed");
    let image = image::open(&out).expect("screenshot readable").to_rgba8();
    assert_eq!(image.dimensions(), (1440, 900));
    let mut colours = std::collections::HashSet::new();
    for y in (0..900).step_by(9) {
        for x in (0..1440).step_by(9) {
            colours.insert(image.get_pixel(x, y).0);
        }
    }
    assert!(
        colours.len() > 50,
        "screenshot {} looks blank ({} colours)",
        out.display(),
        colours.len()
    );
    let stdout = String::from_utf8_lossy(&gui_out.stdout);
    assert!(stdout.contains("control steps"), "{stdout}");
    eprintln!("screenshot saved to {}", out.display());
}
