//! `mpcrl compare` / `mpcrl inspect` exit codes and output, run on the built `mpcrl` binary
//! (`target/release/mpcrl`; this dev-only package cannot depend on the app, so the test skips with
//! a message when the binary has not been built: `cargo build --release -p mpcrl-app`).

use std::path::PathBuf;
use std::process::Command;

use mpcrl_recordings::synthetic::{Perturbation, SyntheticSpec, write_synthetic};

fn mpcrl_binary() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let bin = exe.parent()?.parent()?.join("mpcrl");
    bin.exists().then_some(bin)
}

#[test]
fn compare_exits_0_within_1_outside_2_unreadable_and_inspect_reports_truncation() {
    let Some(mpcrl) = mpcrl_binary() else {
        // CI (scripts/test-all.sh) builds the whole workspace, so the binary must be there.
        assert!(
            std::env::var_os("MPCRL_REQUIRE_PYTHON_CHECKS").is_none(),
            "record_cli: target/release/mpcrl not built, and checks are required"
        );
        println!("record_cli: SKIPPED (target/release/mpcrl not built)");
        return;
    };
    let dir = std::env::temp_dir().join(format!("mpcrl-record-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (a, b, c) = (dir.join("a.mcap"), dir.join("b.mcap"), dir.join("c.mcap"));
    write_synthetic(&a, &SyntheticSpec::default()).expect("a");
    write_synthetic(&b, &SyntheticSpec::default()).expect("b");
    let p = Perturbation {
        step: 20,
        env: 1,
        body: 2,
        delta_m: 0.01,
    };
    write_synthetic(
        &c,
        &SyntheticSpec {
            perturbation: Some(p),
            ..SyntheticSpec::default()
        },
    )
    .expect("c");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(&mpcrl).args(args).output().expect("run mpcrl");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
        )
    };
    let (code, _) = run(&["compare".as_ref(), a.as_os_str(), b.as_os_str()]);
    assert_eq!(code, Some(0));
    let (code, text) = run(&["compare".as_ref(), a.as_os_str(), c.as_os_str()]);
    assert_eq!(code, Some(1), "{text}");
    assert!(
        text.contains("/sim/bodies") && text.contains("position_m") && text.contains("env 1"),
        "{text}"
    );
    let tol = dir.join("tol.toml");
    std::fs::write(
        &tol,
        "[topics.\"/sim/bodies\"]\nabs = 0.02\n[topics.\"/scene\"]\nignore = true\n",
    )
    .expect("tol");
    let (code, text) = run(&[
        "compare".as_ref(),
        a.as_os_str(),
        c.as_os_str(),
        "--tolerances".as_ref(),
        tol.as_os_str(),
    ]);
    assert_eq!(code, Some(0), "{text}");
    let missing = dir.join("missing.mcap");
    let (code, _) = run(&["compare".as_ref(), a.as_os_str(), missing.as_os_str()]);
    assert_eq!(code, Some(2));
    std::fs::write(&tol, "absolute = 1\n").expect("bad tol");
    let (code, _) = run(&[
        "compare".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--tolerances".as_ref(),
        tol.as_os_str(),
    ]);
    assert_eq!(
        code,
        Some(2),
        "a malformed tolerance file is unreadable input"
    );

    let bytes = std::fs::read(&a).expect("read");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("cut");
    let (code, text) = run(&["inspect".as_ref(), cut.as_os_str()]);
    assert_eq!(code, Some(0));
    assert!(
        text.contains("TRUNCATED") && text.contains("/mpc/plan") && text.contains("seed = 7"),
        "{text}"
    );
    let (code, text) = run(&["inspect".as_ref(), a.as_os_str()]);
    assert_eq!(code, Some(0));
    assert!(
        text.contains("complete") && text.contains("535 messages"),
        "{text}"
    );
    let (code, _) = run(&["inspect".as_ref(), missing.as_os_str()]);
    assert_eq!(code, Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
