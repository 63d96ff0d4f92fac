//! `mpcrl record --render` adds off-screen frames (PNG in `foxglove.CompressedImage` on
//! `/render/frame`) every `--render-every` policy steps; they decode to images of the requested
//! size that show a scene (many colours), not a blank target.
use std::collections::HashSet;
use std::path::Path;
use std::process::Command;

use mpcrl_recordings::{Payload, Reader};

#[test]
fn record_render_writes_decodable_frames() {
    let dir = std::env::temp_dir().join(format!("mpcrl-record-render-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("run.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "record",
            "MPC-Guided-Locomotion-Biped",
            "--seed",
            "3",
            "--steps",
            "10",
            "--render",
        ])
        .args(["--render-every", "5", "--render-size", "320x180", "-o"])
        .arg(&file)
        .args(["--env.scene.num-envs", "2"])
        .output()
        .expect("run mpcrl record");
    assert!(
        out.status.success(),
        "mpcrl record --render failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    let mut frames = Vec::new();
    let mut reader = Reader::open(&file).expect("open");
    while let Some(m) = reader.next_message().expect("message") {
        if let Payload::Image(img) = m.payload(Path::new(&file)).expect("decode") {
            assert_eq!(img.format, "png");
            let png = image::load_from_memory(&img.data)
                .expect("a PNG")
                .to_rgba8();
            assert_eq!((png.width(), png.height()), (320, 180));
            let colours: HashSet<[u8; 4]> = png.pixels().map(|p| p.0).collect();
            assert!(
                colours.len() > 50,
                "a rendered scene, not a blank image ({} colours)",
                colours.len()
            );
            frames.push(m.log_time_ns);
        }
    }
    // Steps 5 and 10 at 20 ms per policy step.
    assert_eq!(frames, vec![100_000_000, 200_000_000]);

    let bad = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "record",
            "MPC-Guided-Locomotion-Biped",
            "--steps",
            "1",
            "--render",
            "--render-size",
            "10x10",
            "-o",
        ])
        .arg(dir.join("bad.mcap"))
        .output()
        .expect("run mpcrl record");
    assert!(!bad.status.success());
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("16..=4096"),
        "the error names the valid range"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
