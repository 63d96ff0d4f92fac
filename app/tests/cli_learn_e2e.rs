//! `mpcrl train | play | eval | export` end to end with the built binary: a tiny run (4 envs,
//! 2 iterations), the seed's resume flags, play metrics, both eval protocols in markdown and
//! CSV, ONNX export, and the errors for unknown override paths and tasks.
use std::path::{Path, PathBuf};
use std::process::Command;

fn mpcrl(args: &[&str], cwd: &Path) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

const TINY: &[&str] = &[
    "--env.scene.num-envs",
    "4",
    "--agent.num-steps-per-env",
    "8",
    "--agent.max-iterations",
    "2",
    "--agent.save-interval",
    "1",
    "--agent.algorithm.num-mini-batches",
    "2",
    "--agent.algorithm.num-learning-epochs",
    "1",
    "--agent.policy.actor-hidden-dims",
    "16",
    "--agent.policy.critic-hidden-dims",
    "16",
    "--no-progress",
];

fn line_value(stdout: &str, key: &str) -> String {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix(key))
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

#[test]
fn train_resume_play_eval_export() {
    let tmp = std::env::temp_dir().join(format!("mpcrl-cli-learn-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).unwrap();
    // The seed's task name, as an alias, with a seed flag.
    let mut a = vec!["train", "Mjlab-MPC-Guided-Locomotion-Biped", "--seed", "3"];
    a.extend_from_slice(TINY);
    let (ok, out, err) = mpcrl(&a, &tmp);
    assert!(ok, "{out}\n{err}");
    let run = PathBuf::from(line_value(&out, "run directory:"));
    let run = if run.is_absolute() {
        run
    } else {
        tmp.join(run)
    };
    assert!(
        run.starts_with(tmp.join("runs").join("MPC-Guided-Locomotion-Biped")),
        "{}",
        run.display()
    );
    for f in [
        "config.toml",
        "metrics.csv",
        "model_1.pt",
        "model_2.pt",
        "curves/mean_step_reward.png",
    ] {
        assert!(run.join(f).is_file(), "{f}");
    }
    assert_eq!(line_value(&out, "iterations:"), "2");
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        cfg.contains("seed = 3") && cfg.contains("num_envs = 4"),
        "{cfg}"
    );

    // Resume with the seed's flags.
    let name = run.file_name().unwrap().to_str().unwrap().to_string();
    let mut a = vec![
        "train",
        "MPC-Guided-Locomotion-Biped",
        "--agent.resume",
        "True",
        "--agent.load-run",
        &name,
        "--agent.load-checkpoint",
        "model_2.pt",
    ];
    a.extend_from_slice(TINY);
    a.extend_from_slice(&["--agent.max-iterations", "3"]);
    let (ok, out, err) = mpcrl(&a, &tmp);
    assert!(ok, "{out}\n{err}");
    assert_eq!(line_value(&out, "iterations:"), "3");
    assert!(
        line_value(&out, "resumed from:").ends_with("model_2.pt"),
        "{out}"
    );

    let ck = run.join("model_2.pt");
    let ck_s = ck.to_str().unwrap();
    let (ok, out, err) = mpcrl(
        &[
            "play",
            "MPC-Guided-Locomotion-Biped",
            "--checkpoint",
            ck_s,
            "--steps",
            "10",
        ],
        &tmp,
    );
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("| RMSE vx [m/s] |") && out.contains("| envs × steps | 4 × 10 |"),
        "{out}"
    );

    let eval = |extra: &[&str]| {
        let mut a = vec!["eval", "MPC-Guided-Locomotion-Biped", "--checkpoint", ck_s];
        a.extend_from_slice(extra);
        mpcrl(&a, &tmp)
    };
    let (ok, out, err) = eval(&["--protocol", "velocity-rmse", "--steps", "10"]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("| in-distribution |") && out.contains("| ood +50 % |"),
        "{out}"
    );
    let (ok, out, err) = eval(&[
        "--protocol",
        "push-recovery",
        "--format",
        "csv",
        "--max-force",
        "50",
        "--force-step",
        "25",
    ]);
    assert!(ok, "{out}\n{err}");
    let rows: Vec<&str> = out.lines().collect();
    assert_eq!(rows[0], "direction_deg,largest_survived_n");
    let dirs: Vec<&str> = rows[1..]
        .iter()
        .map(|r| r.split(',').next().unwrap())
        .collect();
    assert_eq!(dirs, vec!["0", "90", "180", "270"]);

    // Command sweep: 3 points per axis over the preset's training ranges (v_x −0.5…1,
    // v_y ±0.75, ω_z ±1), one fixed command per row.
    let (ok, out, err) = eval(&[
        "--protocol",
        "velocity-sweep",
        "--format",
        "csv",
        "--points",
        "3",
        "--steps",
        "10",
    ]);
    assert!(ok, "{out}\n{err}");
    let rows: Vec<Vec<String>> = out
        .lines()
        .skip_while(|l| !l.starts_with("axis,"))
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    let got: Vec<(String, f64)> = rows
        .iter()
        .map(|r| (r[0].clone(), r[1].parse().unwrap()))
        .collect();
    let want = [
        ("vx", -0.5),
        ("vx", 0.25),
        ("vx", 1.0),
        ("vy", -0.75),
        ("vy", 0.0),
        ("vy", 0.75),
        ("wz", -1.0),
        ("wz", 0.0),
        ("wz", 1.0),
    ];
    assert_eq!(got.len(), want.len(), "{out}");
    for ((axis, c), (wa, wc)) in got.iter().zip(want) {
        assert_eq!(axis, wa);
        assert!((c - wc).abs() < 1e-6, "{axis} command {c}, expected {wc}");
    }
    for (r, (_, c)) in rows.iter().zip(want) {
        let axis = ["vx", "vy", "wz"].iter().position(|a| *a == r[0]).unwrap();
        let mean: f64 = r[2 + axis].parse().unwrap();
        let rmse: f64 = r[5 + axis].parse().unwrap();
        // RMSE ≥ |mean error| (Jensen), up to the printed rounding.
        assert!(rmse + 1e-3 >= (mean - c).abs(), "row {r:?}");
    }
    let (ok, _, err) = eval(&["--protocol", "velocity-sweep", "--points", "1"]);
    assert!(
        !ok && err.contains("--points 1") && err.contains("≥ 2"),
        "{err}"
    );

    let onnx = tmp.join("policy.onnx");
    let (ok, out, err) = mpcrl(
        &[
            "export",
            "--checkpoint",
            ck_s,
            "--onnx",
            onnx.to_str().unwrap(),
        ],
        &tmp,
    );
    assert!(ok, "{out}\n{err}");
    assert!(std::fs::metadata(&onnx).unwrap().len() > 100);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn unknown_paths_and_tasks_fail_with_their_names() {
    let tmp = std::env::temp_dir();
    let (ok, _, err) = mpcrl(
        &["train", "Locomotion-Biped", "--env.scene.num-env", "4"],
        &tmp,
    );
    assert!(!ok);
    assert!(
        err.contains("env.scene.num_env") && err.contains("env.scene"),
        "{err}"
    );
    let (ok, _, err) = mpcrl(&["train", "Walk-Fast", "--agent.max-iterations", "1"], &tmp);
    assert!(!ok);
    assert!(
        err.contains("Walk-Fast") && err.contains("MPC-Guided-Locomotion-Biped"),
        "{err}"
    );
    let (ok, _, err) = mpcrl(
        &["train", "Locomotion-Biped", "--agent.resume", "perhaps"],
        &tmp,
    );
    assert!(!ok);
    assert!(err.contains("agent.resume"), "{err}");
}
