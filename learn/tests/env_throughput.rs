//! Throughput measurement of the default biped presets (not a test of speed: it asserts
//! nothing about time). Run with
//! `cargo test --release -p mpcrl-learn --test env_throughput -- --ignored --nocapture`.
use mpcrl_learn::env::manager_env::ManagerEnv;
use mpcrl_learn::env::tasks;
use mpcrl_learn::env::train;
use mpcrl_learn::rl::vec_env::VecEnv;
use std::time::Instant;

fn measure(task: &str, iterations: &str) {
    let tmp = std::env::temp_dir().join(format!("mpcrl-throughput-{}", std::process::id()));
    let cfg = tasks::resolve(
        task,
        &["--agent.max-iterations".to_string(), iterations.to_string()],
    )
    .unwrap();
    // Env alone: zero actions, sim + managers + MPC.
    let mut env = ManagerEnv::new(&cfg).unwrap();
    let n = env.spec().num_envs;
    let a = vec![0.0; n * env.spec().action_dim];
    let t0 = Instant::now();
    let steps = 50;
    for _ in 0..steps {
        env.step(&a);
    }
    let env_secs = t0.elapsed().as_secs_f64();
    let log = env.drain_log();
    let solve_ms = log
        .iter()
        .find(|(k, _)| k == "Mpc/solve_ms")
        .map(|(_, v)| *v)
        .unwrap_or(0.0);
    let solves = (steps as f64 / cfg.env.mpc.run_every_n_steps as f64).ceil();
    println!(
        "{task}: env only {:.0} env steps/s ({} envs × {steps} steps in {env_secs:.2} s; MPC {solve_ms:.1} ms per batched solve ≈ {:.0} % of env time)",
        (n * steps) as f64 / env_secs,
        n,
        100.0 * solve_ms * 1e-3 * solves / env_secs
    );
    let mut rows = Vec::new();
    let s = train::train(&cfg, &tmp, &mut |r, _| {
        rows.push((
            r.metrics.collection_secs,
            r.metrics.learn_secs,
            r.metrics.steps_per_sec,
        ));
    })
    .unwrap();
    for (i, (c, l, sps)) in rows.iter().enumerate() {
        println!(
            "{task}: iteration {}: collection {c:.2} s, update {l:.2} s, {sps:.0} steps/s overall",
            i + 1
        );
    }
    println!(
        "{task}: {} env steps in {:.1} s",
        s.total_env_steps, s.wall_secs
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
#[ignore = "measurement, run by hand"]
fn biped_presets_throughput() {
    measure("MPC-Guided-Locomotion-Biped", "3");
    measure("Locomotion-Biped", "3");
}
