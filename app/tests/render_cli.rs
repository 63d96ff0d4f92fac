//! `mpcrl render` end to end: PNG frames of the requested size that change as the envs move, and
//! clear errors for an unknown task or a missing `--out`.

use std::process::Command;

fn mpcrl(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(args)
        .output()
        .expect("run mpcrl")
}

#[test]
fn render_writes_png_frames_of_the_requested_size() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render_cli_frames");
    let _ = std::fs::remove_dir_all(&dir);
    let out = mpcrl(&[
        "render",
        "stand",
        "--out",
        dir.to_str().expect("utf-8"),
        "--frames",
        "2",
        "--steps-per-frame",
        "10",
        "--envs",
        "4",
        "--width",
        "160",
        "--height",
        "120",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success()
        && stderr.contains("no wgpu adapter")
        && std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() != Ok("1")
    {
        eprintln!("skipping: {stderr}");
        return;
    }
    assert!(out.status.success(), "{stderr}");
    let a = image::open(dir.join("frame_00000.png"))
        .expect("frame 0")
        .to_rgba8();
    let b = image::open(dir.join("frame_00001.png"))
        .expect("frame 1")
        .to_rgba8();
    assert_eq!(a.dimensions(), (160, 120));
    assert_eq!(b.dimensions(), (160, 120));
    assert!(!dir.join("frame_00002.png").exists());
    assert_ne!(
        a.as_raw(),
        b.as_raw(),
        "the envs move between frames (random disturbances)"
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("wrote 2 PNGs"));
}

#[test]
fn render_rejects_unknown_tasks_and_missing_out() {
    let out = mpcrl(&["render", "nope", "--out", "/tmp/never-written"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("unknown task `nope`") && stderr.contains("stand"),
        "{stderr}"
    );
    let out = mpcrl(&["render", "stand"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--out"));
}
