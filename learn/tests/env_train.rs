//! A tiny training run end to end (4 envs, 2 iterations, small networks): run directory,
//! resolved config, metrics rows, checkpoints, PNG curves (decoded with Python's zlib), resume,
//! play and export.
use std::path::Path;

use mpcrl_learn::env::tasks;
use mpcrl_learn::env::train;

fn args(s: &[&str]) -> Vec<String> {
    s.iter().map(|x| x.to_string()).collect()
}

fn tiny(task: &str, extra: &[&str]) -> mpcrl_learn::env::config::TaskConfig {
    let mut a = args(&[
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
        "--agent.num-threads",
        "1",
    ]);
    a.extend(args(extra));
    tasks::resolve(task, &a).unwrap()
}

/// Checks a PNG's structure with Python's zlib (skips when python3 is missing unless
/// MPCRL_REQUIRE_PYTHON_CHECKS=1).
fn python_png_check(path: &Path) {
    let script = r#"
import sys, zlib, struct
b = open(sys.argv[1], 'rb').read()
assert b[:8] == b'\x89PNG\r\n\x1a\n'
i, idat, w, h = 8, b'', 0, 0
while i < len(b):
    n = struct.unpack('>I', b[i:i+4])[0]; t = b[i+4:i+8]; d = b[i+8:i+8+n]
    assert zlib.crc32(t + d) == struct.unpack('>I', b[i+8+n:i+12+n])[0]
    if t == b'IHDR': w, h = struct.unpack('>II', d[:8])
    if t == b'IDAT': idat += d
    i += 12 + n
raw = zlib.decompress(idat)
assert len(raw) == h * (3 * w + 1), (len(raw), w, h)
print(w, h)
"#;
    match std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(path)
        .output()
    {
        Ok(out) => assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        ),
        Err(e) => {
            if std::env::var("MPCRL_REQUIRE_PYTHON_CHECKS").as_deref() == Ok("1") {
                panic!("python3 needed: {e}");
            }
            eprintln!("skipping the Python PNG check: {e}");
        }
    }
}

#[test]
fn utc_stamp_matches_hand_dates() {
    assert_eq!(train::utc_stamp(0), "1970-01-01_00-00-00");
    // 2000-03-01 is day 11017 (leap year 2000 has Feb 29).
    assert_eq!(
        train::utc_stamp(11_017 * 86_400 + 3661),
        "2000-03-01_01-01-01"
    );
    assert_eq!(train::utc_stamp(1_765_569_600), "2025-12-12_20-00-00");
}

#[test]
fn tiny_run_writes_a_complete_run_directory_and_resumes() {
    let tmp = std::env::temp_dir().join(format!("mpcrl-env-train-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let cfg = tiny("MPC-Guided-Locomotion-Biped", &[]);
    let mut seen = Vec::new();
    let s = train::train(&cfg, &tmp, &mut |r, env| {
        seen.push(r.iteration);
        // A live weight edit between iterations reaches the env's term table.
        env.apply_edit("env.rewards.pose.weight", "0.25").unwrap();
        let i = env
            .reward_terms()
            .names
            .iter()
            .position(|n| n == "pose")
            .unwrap();
        assert_eq!(env.reward_terms().weights[i], 0.25);
    })
    .unwrap();
    assert_eq!(seen, vec![1, 2]);
    assert_eq!(s.iterations, 2);
    assert_eq!(s.total_env_steps, 2 * 4 * 8);
    assert!(
        s.run_dir
            .starts_with(tmp.join("MPC-Guided-Locomotion-Biped"))
    );
    for f in ["config.toml", "metrics.csv", "model_1.pt", "model_2.pt"] {
        assert!(s.run_dir.join(f).is_file(), "{f}");
    }
    // The resolved config reads back as the same config.
    let text = std::fs::read_to_string(s.run_dir.join("config.toml")).unwrap();
    assert_eq!(tasks::from_toml_str(&text, "config.toml").unwrap(), cfg);
    let csv = std::fs::read_to_string(s.run_dir.join("metrics.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3, "header + 2 rows");
    assert!(lines[0].contains("Episode_Reward/mpc_com") && lines[0].contains("Mpc/failure_rate"));
    assert_eq!(lines[1].split(',').count(), lines[0].split(',').count());
    let png = s.run_dir.join("curves").join("mean_step_reward.png");
    assert!(png.is_file());
    python_png_check(&png);

    // Resume from the latest checkpoint of the latest run and train one more iteration.
    let resumed = tiny(
        "MPC-Guided-Locomotion-Biped",
        &["--agent.resume", "True", "--agent.max-iterations", "3"],
    );
    let r = train::train(&resumed, &tmp, &mut |_, _| {}).unwrap();
    assert_eq!(
        r.resumed_from.as_deref(),
        Some(s.run_dir.join("model_2.pt").as_path())
    );
    assert_eq!(r.iterations, 3);
    assert_eq!(r.total_env_steps, 3 * 4 * 8);
    // An explicit run and checkpoint.
    let name = s.run_dir.file_name().unwrap().to_str().unwrap().to_string();
    let explicit = tiny(
        "MPC-Guided-Locomotion-Biped",
        &[
            "--agent.resume",
            "True",
            "--agent.load-run",
            &name,
            "--agent.load-checkpoint",
            "model_1.pt",
        ],
    );
    let e = train::train(&explicit, &tmp, &mut |_, _| {}).unwrap();
    assert_eq!(e.iterations, 2);
    let missing = tiny(
        "MPC-Guided-Locomotion-Biped",
        &[
            "--agent.resume",
            "True",
            "--agent.load-checkpoint",
            "model_9.pt",
        ],
    );
    let err = train::train(&missing, &tmp, &mut |_, _| {}).unwrap_err();
    assert!(err.to_string().contains("model_9.pt"), "{err}");

    // Play and export from the checkpoint.
    let ck = s.run_dir.join("model_2.pt");
    let pc = train::config_for_checkpoint("MPC-Guided-Locomotion-Biped", &ck, &[]).unwrap();
    let rep = train::play(&pc, &ck, 20).unwrap();
    assert_eq!(rep.num_envs, 4);
    assert!(rep.rmse.iter().all(|x| x.is_finite()));
    let onnx = tmp.join("policy.onnx");
    train::export_onnx(&ck, &onnx).unwrap();
    assert!(std::fs::metadata(&onnx).unwrap().len() > 100);
    let _ = std::fs::remove_dir_all(&tmp);
}
