//! `mpcrl train` writes `recording.mcap` into its run directory: the first envs at every policy
//! step, one iteration message per PPO iteration and a checkpoint event per saved checkpoint.
//! The counts follow from the flags (iterations × steps per env, save interval); the file is
//! read back with the recordings reader.
use std::path::Path;
use std::process::Command;

use mpcrl_recordings::{EventKind, Payload, Reader, inspect};

fn count(report: &mpcrl_recordings::InspectReport, topic: &str) -> u64 {
    report
        .topics
        .iter()
        .find(|t| t.topic == topic)
        .map_or(0, |t| t.messages)
}

#[test]
fn training_run_directory_holds_a_readable_recording() {
    let runs = std::env::temp_dir().join(format!("mpcrl-train-rec-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_mpcrl"))
        .args([
            "train",
            "MPC-Guided-Locomotion-Biped",
            "--env.scene.num-envs",
            "6",
            "--agent.max-iterations",
            "3",
        ])
        .args([
            "--agent.num-steps-per-env",
            "10",
            "--agent.save-interval",
            "2",
            "--no-progress",
            "--runs-dir",
        ])
        .arg(&runs)
        .status()
        .expect("run mpcrl train");
    assert!(status.success(), "mpcrl train failed: {status}");
    let exp = runs.join("MPC-Guided-Locomotion-Biped");
    let run_dir = std::fs::read_dir(&exp)
        .expect("experiment dir")
        .flatten()
        .next()
        .expect("one run")
        .path();
    let file = run_dir.join("recording.mcap");
    let report = inspect(&file).expect("the recording reads");
    assert!(
        report.survival.complete && !report.survival.truncated,
        "a finished run leaves a complete file"
    );
    assert_eq!(report.run.num_envs, 4, "four of the six envs are recorded");
    assert_eq!(report.run.task, "MPC-Guided-Locomotion-Biped");
    assert!(
        report.run.config_toml.contains("num_envs = 6"),
        "the resolved config is embedded"
    );
    // 3 iterations × 10 steps, one message per step.
    assert_eq!(count(&report, "/sim/bodies"), 30);
    assert_eq!(count(&report, "/learn/reward_terms"), 30);
    assert_eq!(count(&report, "/learn/iteration"), 3);
    // The MPC solves every 5 policy steps: 30 steps → 6 solves, plus the plans solved when
    // the envs were initialised (t = 0; time-aligned landmarks read them).
    assert_eq!(count(&report, "/mpc/plan"), 7);

    let mut checkpoints = Vec::new();
    let mut iterations = Vec::new();
    let mut plan_times = Vec::new();
    let mut reader = Reader::open(&file).expect("open");
    while let Some(m) = reader.next_message().expect("message") {
        match m.payload(Path::new(&file)).expect("decode") {
            Payload::Event(e) if e.kind == EventKind::Checkpoint as i32 => checkpoints.push(e.name),
            Payload::Iteration(it) => iterations.push((it.iteration, it.env_steps, m.log_time_ns)),
            Payload::Bodies(b) => assert_eq!(b.position_m.len(), 4 * b.bodies_per_env as usize * 3),
            Payload::MpcPlans(p) => {
                plan_times.push(m.log_time_ns);
                // The planner's own outcome is recorded: it iterated, and the status is set.
                assert_eq!(p.env_ids, vec![0, 1, 2, 3], "plans of the recorded envs");
                assert!(p.iterations.iter().all(|i| *i > 0), "{:?}", p.iterations);
                assert!(p.status.iter().all(|s| *s != 0), "{:?}", p.status);
                assert!(
                    p.primal_residual.iter().all(|r| r.is_finite() && *r >= 0.0),
                    "{:?}",
                    p.primal_residual
                );
                // [measured state, x̂₁…x̂_N] × 9 states and N × 2 foot forces × 3.
                assert_eq!(p.predicted_states.len(), 4 * (p.horizon as usize + 1) * 9);
                assert_eq!(p.predicted_inputs.len(), 4 * p.horizon as usize * 6);
            }
            _ => {}
        }
    }
    assert_eq!(
        checkpoints.len(),
        1,
        "save interval 2 over 3 iterations: model_2.pt (the final model_3.pt is saved after the loop)"
    );
    assert!(checkpoints[0].ends_with("model_2.pt"), "{checkpoints:?}");
    assert!(run_dir.join("model_2.pt").is_file());
    // Iteration i ends after i × 10 steps × 6 envs = 60 i env steps, at sim time i × 10 × 20 ms.
    let expected: Vec<(u64, u64, u64)> = (1..=3).map(|i| (i, 60 * i, i * 200_000_000)).collect();
    assert_eq!(iterations, expected);
    // The initial solve at t = 0, then one after every fifth step (steps 5, 10, …, 30).
    let expected_plans: Vec<u64> = (0..=6).map(|i| i * 100_000_000).collect();
    assert_eq!(plan_times, expected_plans);
    let _ = std::fs::remove_dir_all(&runs);
}
