//! The real `mpcrl gui --replay run.mcap` under Xvfb: the window opens on a recording made by
//! `mpcrl record`, a screenshot (ImageMagick `import`) is not blank and is kept as an artefact
//! (`target/tmp/replay_xvfb.png`), and the window closes cleanly after `--quit-after-secs`.
//! Skips with a message when Xvfb or `import` is missing, unless `MPCRL_REQUIRE_PYTHON_CHECKS=1`.

mod common;

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use common::xvfb::{Xvfb, colours, tools_or_skip};

#[test]
fn replay_window_opens_under_xvfb() {
    if !tools_or_skip("replay_xvfb") {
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

    let x = Xvfb::start(800);
    let shot_path = tmp.join("replay_xvfb.png");
    let _ = std::fs::remove_file(&shot_path);
    let gui = x
        .mpcrl()
        .args(["gui", "--replay"])
        .arg(&file)
        .args(["--quit-after-secs", "7"])
        .spawn()
        .expect("start mpcrl gui --replay");
    std::thread::sleep(Duration::from_secs(4));
    let shot = x.screenshot(&shot_path);
    let gui_out = gui.wait_with_output().expect("gui exits");
    drop(x);
    let _ = std::fs::remove_file(&file);
    assert!(
        gui_out.status.success(),
        "mpcrl gui --replay failed: {}",
        String::from_utf8_lossy(&gui_out.stderr)
    );
    assert!(shot, "import failed");
    let image = image::open(&shot_path).expect("screenshot").to_rgba8();
    let n = colours(&image);
    assert!(
        n > 50,
        "screenshot {} looks blank ({n} colours)",
        shot_path.display()
    );
}
