// PPO update time per 1M samples, Rust (hand-written MLP on matrixmultiply) vs PyTorch CPU,
// measured in one run with interleaved rounds.
//
// Shapes follow the MPC-RL spec (§5): actor 95 → 512-256-128 → 28 (ELU), critic 116 → … → 1,
// rollout 4096 envs × 24 steps = 98,304 samples, 4 mini-batches of 24,576, 5 epochs (20
// gradient steps per iteration). One PPO update of 1M collected samples is
// `1e6 / 98,304 × 20 = 203.45` mini-batch steps; each side times `steps` steps (default 4 =
// one epoch) per round and the result is scaled to that.
//
// Run: `cargo bench -p mpcrl-learn --bench ppo_update` (needs `[[bench]] harness = false` in
// `learn/Cargo.toml`) or `cargo run --release -p mpcrl-learn --example ppo_update`.
// Environment: `PPO_BENCH_ROUNDS` (default 3), `PPO_BENCH_STEPS` (default 4),
// `MATMUL_NUM_THREADS` (matrixmultiply threads; torch gets the same count; set
// `RAYON_NUM_THREADS` to the same value for the element-wise passes),
// `PPO_BENCH_TORCH_SCRIPT` (path of `scripts/bench/ppo_torch.py`). Needs `python3`
// with `torch` for the baseline; without it only the Rust side is reported.

use std::process::Command;
use std::time::Instant;

use mpcrl_learn::rl::config::{LrSchedule, PpoConfig};
use mpcrl_learn::rl::nn::Network;
use mpcrl_learn::rl::ppo::{ActorCritic, Ppo};
use mpcrl_learn::rl::rng::Rng;
use mpcrl_learn::rl::storage::RolloutStorage;

const NUM_ENVS: usize = 4096;
const STEPS_PER_ENV: usize = 24;
const ACTOR_OBS: usize = 95;
const CRITIC_OBS: usize = 116;
const ACTIONS: usize = 28;
const MINI_BATCHES: usize = 4;

/// Process CPU seconds (all threads) from /proc/self/stat (utime + stime, clock ticks of 1/100 s).
fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let rounds = env_usize("PPO_BENCH_ROUNDS", 3);
    let steps = env_usize("PPO_BENCH_STEPS", 4).max(1);
    let threads = env_usize(
        "MATMUL_NUM_THREADS",
        std::thread::available_parallelism().map_or(1, |n| n.get()),
    );
    let mut cfg = PpoConfig::default();
    cfg.algorithm.num_mini_batches = MINI_BATCHES;
    // One epoch of `MINI_BATCHES` steps per timed call; `steps` rounds it up to whole epochs.
    cfg.algorithm.num_learning_epochs = steps.div_ceil(MINI_BATCHES);
    cfg.algorithm.schedule = LrSchedule::Adaptive;
    let timed_steps = cfg.algorithm.num_learning_epochs * MINI_BATCHES;
    let mut rng = Rng::seed_from_u64(0);
    let policy = ActorCritic::new(&cfg, ACTOR_OBS, CRITIC_OBS, ACTIONS, &mut rng);

    // A synthetic but consistent rollout: actions sampled from the initial policy.
    let n = NUM_ENVS * STEPS_PER_ENV;
    let mut st = RolloutStorage::new(NUM_ENVS, STEPS_PER_ENV, ACTOR_OBS, CRITIC_OBS, ACTIONS);
    st.actor_obs = (0..n * ACTOR_OBS).map(|_| rng.normal_f32()).collect();
    st.critic_obs = (0..n * CRITIC_OBS).map(|_| rng.normal_f32()).collect();
    let mut mu = Vec::new();
    if let Err(e) = policy.actor.forward(&st.actor_obs, n, &mut mu) {
        eprintln!("actor forward failed: {e}");
        return;
    }
    let mut values = Vec::new();
    if let Err(e) = policy.critic.forward(&st.critic_obs, n, &mut values) {
        eprintln!("critic forward failed: {e}");
        return;
    }
    st.actions = mu.iter().map(|m| m + rng.normal_f32()).collect();
    st.log_probs = (0..n)
        .map(|i| {
            (0..ACTIONS)
                .map(|a| {
                    let z = st.actions[i * ACTIONS + a] - mu[i * ACTIONS + a];
                    -0.5 * z * z - 0.918_938_5
                })
                .sum()
        })
        .collect();
    st.mu = mu;
    st.sigma = vec![1.0; n * ACTIONS];
    st.returns = values.iter().map(|v| v + rng.normal_f32()).collect();
    st.values = values;
    st.advantages = (0..n).map(|_| rng.normal_f32()).collect();
    st.step = STEPS_PER_ENV;
    let mut ppo = Ppo::new(policy, cfg.algorithm.clone());
    let steps_per_million = 1e6 / n as f64 * (5 * MINI_BATCHES) as f64;

    println!(
        "PPO update benchmark: actor {ACTOR_OBS}→512-256-128→{ACTIONS}, critic {CRITIC_OBS}→…→1, \
         minibatch {}, {timed_steps} steps per round, {rounds} rounds, {threads} threads",
        n / MINI_BATCHES
    );
    // Warm-up (page faults, packing buffers).
    if let Err(e) = ppo.update(&st, &mut rng) {
        eprintln!("update failed: {e}");
        return;
    }
    let torch_script = std::env::var("PPO_BENCH_TORCH_SCRIPT").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/bench/ppo_torch.py").to_string()
    });
    let mut rows = Vec::new();
    for round in 0..rounds {
        let c0 = process_cpu_secs();
        let t0 = Instant::now();
        if let Err(e) = ppo.update(&st, &mut rng) {
            eprintln!("update failed: {e}");
            return;
        }
        let wall = t0.elapsed().as_secs_f64() / timed_steps as f64;
        let cpu = match (c0, process_cpu_secs()) {
            (Some(a), Some(b)) => (b - a) / timed_steps as f64,
            _ => f64::NAN,
        };
        let torch = Command::new("python3")
            .arg(&torch_script)
            .args([
                "--threads",
                &threads.to_string(),
                "--steps",
                &timed_steps.to_string(),
            ])
            .args(["--minibatch", &(n / MINI_BATCHES).to_string()])
            .output()
            .ok()
            .filter(|o| {
                if !o.status.success() {
                    eprintln!(
                        "torch baseline failed: {}",
                        String::from_utf8_lossy(&o.stderr)
                    );
                }
                o.status.success()
            })
            .and_then(|o| serde_json::from_slice::<serde_json::Value>(&o.stdout).ok());
        let (tw, tc) = torch
            .as_ref()
            .map(|j| {
                (
                    j.get("wall_secs_per_step")
                        .and_then(|v| v.as_f64())
                        .unwrap_or(f64::NAN),
                    j.get("cpu_secs_per_step")
                        .and_then(|v| v.as_f64())
                        .unwrap_or(f64::NAN),
                )
            })
            .unwrap_or((f64::NAN, f64::NAN));
        println!(
            "round {round}: rust {:.3} s/step wall, {:.3} s/step cpu | torch {:.3} wall, {:.3} cpu | \
             ratio wall {:.2}×, cpu {:.2}×",
            wall,
            cpu,
            tw,
            tc,
            wall / tw,
            cpu / tc
        );
        rows.push((wall, cpu, tw, tc));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let rw = median(rows.iter().map(|r| r.0).collect());
    let rc = median(rows.iter().map(|r| r.1).collect());
    let tw = median(rows.iter().map(|r| r.2).collect());
    let tc = median(rows.iter().map(|r| r.3).collect());
    let ratio_wall = median(rows.iter().map(|r| r.0 / r.2).collect());
    let ratio_cpu = median(rows.iter().map(|r| r.1 / r.3).collect());
    println!("| per 1M samples (5 epochs × 4 mini-batches) | wall s | cpu s |");
    println!("|---|---|---|");
    println!(
        "| Rust (matrixmultiply) | {:.1} | {:.1} |",
        rw * steps_per_million,
        rc * steps_per_million
    );
    println!(
        "| PyTorch CPU | {:.1} | {:.1} |",
        tw * steps_per_million,
        tc * steps_per_million
    );
    println!(
        "| ratio Rust / PyTorch (median of per-round ratios) | {ratio_wall:.2}× | {ratio_cpu:.2}× |"
    );
}
