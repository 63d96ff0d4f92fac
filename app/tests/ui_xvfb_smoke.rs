//! The real `mpcrl gui` binary under Xvfb for a few seconds, screenshot taken with ImageMagick's
//! `import` and saved as a test artefact. Skips with a message when Xvfb or `import` is missing,
//! unless `MPCRL_REQUIRE_PYTHON_CHECKS=1` (CI installs both).

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::xvfb::{Xvfb, colours, tools_or_skip};

#[test]
fn gui_starts_under_xvfb_and_draws_the_workbench() {
    if !tools_or_skip("ui_xvfb_smoke") {
        return;
    }
    let x = Xvfb::start(100);
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gui_xvfb.png");
    let _ = std::fs::remove_file(&out);
    let gui = x
        .mpcrl()
        .args([
            "gui",
            "MPC-Guided-Locomotion-Biped",
            "--envs",
            "4",
            "--run",
            "--quit-after-secs",
            "8",
        ])
        .spawn()
        .expect("start mpcrl gui");
    std::thread::sleep(Duration::from_secs(5));
    let shot = x.screenshot(&out);
    let gui_out = gui.wait_with_output().expect("gui exits");
    drop(x);
    assert!(
        gui_out.status.success(),
        "mpcrl gui failed: {}",
        String::from_utf8_lossy(&gui_out.stderr)
    );
    assert!(shot, "import failed");
    let image = image::open(&out).expect("screenshot readable").to_rgba8();
    assert_eq!(image.dimensions(), (1440, 900));
    let n = colours(&image);
    assert!(
        n > 50,
        "screenshot {} looks blank ({n} colours)",
        out.display()
    );
    let stdout = String::from_utf8_lossy(&gui_out.stdout);
    assert!(stdout.contains("control steps"), "{stdout}");
    eprintln!("screenshot saved to {}", out.display());
}
