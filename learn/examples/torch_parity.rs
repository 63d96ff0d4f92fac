//! rsl_rl parity check against PyTorch autograd (not a test: torch is not a test dependency).
//! Writes weights and one mini-batch to a directory, runs `scripts/bench/ppo_torch.py --parity`
//! on it, and compares the loss terms, the full gradient (before clipping) and the parameters
//! after gradient clipping + one Adam step; then runs a full `Ppo::update` (2 epochs × 2
//! mini-batches, adaptive learning rate) against rsl_rl's update loop in PyTorch
//! (`--parity-update`) on the same permutation, comparing losses, KL, the learning rate and
//! the final parameters.
//! `cargo run --release -p mpcrl-learn --example torch_parity` (needs python3 with torch).

use std::path::Path;
use std::process::Command;

use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::nn::{Adam, Network, clip_grad_norm};
use mpcrl_learn::rl::ppo::{ActorCritic, MiniBatch, Ppo};
use mpcrl_learn::rl::rng::Rng;
use mpcrl_learn::rl::storage::RolloutStorage;

fn write(dir: &Path, name: &str, v: &[f32]) -> std::io::Result<()> {
    std::fs::write(
        dir.join(format!("{name}.f32")),
        v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>(),
    )
}

fn read(dir: &Path, name: &str) -> std::io::Result<Vec<f32>> {
    Ok(std::fs::read(dir.join(format!("{name}.f32")))?
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

fn max_diff(a: &[f32], b: &[f32]) -> (f32, f32) {
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    let s = b.iter().map(|y| y.abs()).fold(0.0f32, f32::max);
    (d, s)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::temp_dir().join(format!("mpcrl-torch-parity-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let cfg = PpoConfig::default();
    let (b, da, dc, a_dim) = (2048usize, 95usize, 116usize, 28usize);
    let mut rng = Rng::seed_from_u64(5);
    let mut ac = ActorCritic::new(&cfg, da, dc, a_dim, &mut rng);
    ac.std = (0..a_dim).map(|i| 0.6 + 0.02 * i as f32).collect();
    let ao: Vec<f32> = (0..b * da).map(|_| rng.normal_f32()).collect();
    let co: Vec<f32> = (0..b * dc).map(|_| rng.normal_f32()).collect();
    let mut mu = Vec::new();
    ac.actor.forward(&ao, b, &mut mu)?;
    let mut v = Vec::new();
    ac.critic.forward(&co, b, &mut v)?;
    let act: Vec<f32> = (0..b * a_dim)
        .map(|j| mu[j] + ac.std[j % a_dim] * rng.normal_f32())
        .collect();
    let old_lp: Vec<f32> = (0..b)
        .map(|i| {
            let lp: f32 = (0..a_dim)
                .map(|a| {
                    let z = (act[i * a_dim + a] - mu[i * a_dim + a]) / ac.std[a];
                    -0.5 * z * z - ac.std[a].ln() - 0.918_938_5
                })
                .sum();
            lp + rng.uniform_range_f32(-0.4, 0.4)
        })
        .collect();
    let old_mu: Vec<f32> = mu.iter().map(|m| m + 0.05 * rng.normal_f32()).collect();
    let old_sigma: Vec<f32> = (0..b * a_dim).map(|j| ac.std[j % a_dim] * 1.1).collect();
    let v_old: Vec<f32> = v
        .iter()
        .map(|x| x + rng.uniform_range_f32(-0.4, 0.4))
        .collect();
    let ret: Vec<f32> = v.iter().map(|x| x + rng.normal_f32()).collect();
    let adv: Vec<f32> = (0..b).map(|_| rng.normal_f32()).collect();
    for (n, d) in [
        ("actor_params", ac.actor.params()),
        ("critic_params", ac.critic.params()),
        ("std", &ac.std[..]),
        ("ao", &ao[..]),
        ("co", &co[..]),
        ("act", &act[..]),
        ("old_lp", &old_lp[..]),
        ("old_mu", &old_mu[..]),
        ("old_sigma", &old_sigma[..]),
        ("v_old", &v_old[..]),
        ("ret", &ret[..]),
        ("adv", &adv[..]),
    ] {
        write(&dir, n, d)?;
    }
    let algo = &cfg.algorithm;
    let meta = serde_json::json!({
        "batch": b, "actor_obs": da, "critic_obs": dc, "actions": a_dim,
        "actor_hidden": cfg.actor.hidden_dims, "critic_hidden": cfg.critic.hidden_dims,
        "lr": algo.learning_rate, "clip": algo.clip_param, "value_loss_coef": algo.value_loss_coef,
        "entropy_coef": algo.entropy_coef, "max_grad_norm": algo.max_grad_norm,
    });
    std::fs::write(dir.join("meta.json"), meta.to_string())?;

    let mb = MiniBatch {
        size: b,
        actor_obs: &ao,
        critic_obs: &co,
        actions: &act,
        old_log_probs: &old_lp,
        old_mu: &old_mu,
        old_sigma: &old_sigma,
        target_values: &v_old,
        returns: &ret,
        advantages: &adv,
        kl_rows: b,
    };
    let mut grads = ac.zero_grads();
    let terms = ac.loss_and_grad(&mb, algo, &mut grads)?;
    let mut g_all: Vec<f32> = grads.actor.clone();
    g_all.extend(&grads.critic);
    g_all.extend(&grads.std);
    let norm = clip_grad_norm(
        &mut [&mut grads.actor, &mut grads.critic, &mut grads.std],
        algo.max_grad_norm,
    );
    let mut adam = Adam::new(ac.num_params(), algo.learning_rate);
    let ActorCritic {
        actor, critic, std, ..
    } = &mut ac;
    adam.step(&mut [
        (actor.params_mut(), &grads.actor),
        (critic.params_mut(), &grads.critic),
        (std.as_mut_slice(), &grads.std),
    ])?;
    let mut p_all: Vec<f32> = ac.actor.params().to_vec();
    p_all.extend(ac.critic.params());
    p_all.extend(&ac.std);

    let script = std::env::var("PPO_BENCH_TORCH_SCRIPT").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/bench/ppo_torch.py").to_string()
    });
    let out = Command::new("python3")
        .arg(&script)
        .arg("--parity")
        .arg(&dir)
        .output()?;
    if !out.status.success() {
        return Err(format!("torch failed: {}", String::from_utf8_lossy(&out.stderr)).into());
    }
    let tl: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("torch_loss.json"))?)?;
    let get = |k: &str| tl.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    println!("| quantity | Rust | PyTorch | abs diff |");
    println!("|---|---|---|---|");
    for (k, r) in [
        ("surrogate", terms.surrogate),
        ("value", terms.value),
        ("entropy", terms.entropy),
        ("total", terms.total),
        ("kl", terms.kl),
        ("grad_norm", norm),
    ] {
        println!(
            "| {k} | {r:.7} | {:.7} | {:.2e} |",
            get(k),
            (r as f64 - get(k)).abs()
        );
    }
    let tg = read(&dir, "torch_grads")?;
    let (dg, sg) = max_diff(&g_all, &tg);
    println!(
        "| gradient (all {} params) | | max |g| {sg:.3e} | {dg:.2e} ({:.1e} of max) |",
        tg.len(),
        dg / sg
    );
    let tp = read(&dir, "torch_params_after")?;
    let (dp, _) = max_diff(&p_all, &tp);
    let within = p_all
        .iter()
        .zip(&tp)
        .filter(|(a, b)| (*a - *b).abs() <= 1e-6)
        .count();
    println!(
        "| params after clip + Adam (lr {}) | | | max {dp:.2e}; {within}/{} within 1e-6 |",
        algo.learning_rate,
        tp.len()
    );

    // Full update: the same data as a 4096-sample rollout (the first 2048 rows above plus 2048
    // more), 2 epochs × 2 mini-batches.
    let n = 2 * b;
    let mut rng2 = Rng::seed_from_u64(6);
    let mut ac = ActorCritic::new(&cfg, da, dc, a_dim, &mut rng2);
    ac.std = (0..a_dim).map(|i| 0.6 + 0.02 * i as f32).collect();
    let mut st = RolloutStorage::new(n, 1, da, dc, a_dim);
    st.actor_obs = (0..n * da).map(|_| rng2.normal_f32()).collect();
    st.critic_obs = (0..n * dc).map(|_| rng2.normal_f32()).collect();
    let mut mu = Vec::new();
    ac.actor.forward(&st.actor_obs, n, &mut mu)?;
    let mut v = Vec::new();
    ac.critic.forward(&st.critic_obs, n, &mut v)?;
    st.actions = (0..n * a_dim)
        .map(|j| mu[j] + ac.std[j % a_dim] * rng2.normal_f32())
        .collect();
    st.log_probs = (0..n)
        .map(|i| {
            (0..a_dim)
                .map(|a| {
                    let z = (st.actions[i * a_dim + a] - mu[i * a_dim + a]) / ac.std[a];
                    -0.5 * z * z - ac.std[a].ln() - 0.918_938_5
                })
                .sum::<f32>()
                + rng2.uniform_range_f32(-0.2, 0.2)
        })
        .collect();
    st.mu = mu.iter().map(|m| m + 0.02 * rng2.normal_f32()).collect();
    st.sigma = (0..n * a_dim).map(|j| ac.std[j % a_dim]).collect();
    st.values = v
        .iter()
        .map(|x| x + rng2.uniform_range_f32(-0.3, 0.3))
        .collect();
    st.returns = v.iter().map(|x| x + rng2.normal_f32()).collect();
    st.advantages = (0..n).map(|_| rng2.normal_f32()).collect();
    st.step = 1;
    let mut algo = cfg.algorithm.clone();
    algo.num_learning_epochs = 2;
    algo.num_mini_batches = 2;
    for (name, d) in [
        ("actor_params", ac.actor.params()),
        ("critic_params", ac.critic.params()),
        ("std", &ac.std[..]),
        ("ao", &st.actor_obs[..]),
        ("co", &st.critic_obs[..]),
        ("act", &st.actions[..]),
        ("old_lp", &st.log_probs[..]),
        ("old_mu", &st.mu[..]),
        ("old_sigma", &st.sigma[..]),
        ("v_old", &st.values[..]),
        ("ret", &st.returns[..]),
        ("adv", &st.advantages[..]),
    ] {
        write(&dir, name, d)?;
    }
    let mut update_rng = Rng::seed_from_u64(77);
    let perm = update_rng.clone().permutation(n);
    std::fs::write(
        dir.join("perm.u64"),
        perm.iter()
            .flat_map(|&i| (i as u64).to_le_bytes())
            .collect::<Vec<u8>>(),
    )?;
    let meta = serde_json::json!({
        "batch": n, "actor_obs": da, "critic_obs": dc, "actions": a_dim,
        "actor_hidden": cfg.actor.hidden_dims, "critic_hidden": cfg.critic.hidden_dims,
        "lr": algo.learning_rate, "clip": algo.clip_param, "value_loss_coef": algo.value_loss_coef,
        "entropy_coef": algo.entropy_coef, "max_grad_norm": algo.max_grad_norm,
        "desired_kl": algo.desired_kl, "min_lr": algo.min_learning_rate, "max_lr": algo.max_learning_rate,
        "epochs": algo.num_learning_epochs, "num_mini_batches": algo.num_mini_batches,
    });
    std::fs::write(dir.join("meta.json"), meta.to_string())?;
    let mut ppo = Ppo::new(ac, algo);
    let stats = ppo.update(&st, &mut update_rng)?;
    let out = Command::new("python3")
        .arg(&script)
        .arg("--parity-update")
        .arg(&dir)
        .output()?;
    if !out.status.success() {
        return Err(format!("torch failed: {}", String::from_utf8_lossy(&out.stderr)).into());
    }
    let tu: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("torch_update.json"))?)?;
    let get = |k: &str| tu.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
    let torch_lr = tu
        .get("lrs")
        .and_then(|v| v.as_array())
        .and_then(|a| a.last())
        .and_then(|v| v.as_f64())
        .unwrap_or(f64::NAN);
    println!();
    println!("| full update, 2 epochs × 2 mini-batches of {b} | Rust | PyTorch | abs diff |");
    println!("|---|---|---|---|");
    for (k, r) in [
        ("value", stats.value_loss),
        ("surrogate", stats.surrogate_loss),
        ("entropy", stats.entropy),
        ("kl", stats.kl),
    ] {
        println!(
            "| mean {k} | {r:.7} | {:.7} | {:.2e} |",
            get(k),
            (r as f64 - get(k)).abs()
        );
    }
    println!(
        "| learning rate after | {:.6e} | {torch_lr:.6e} | {:.1e} | (torch per step: {:?})",
        stats.learning_rate,
        (stats.learning_rate as f64 - torch_lr).abs(),
        tu.get("lrs")
    );
    let tp = read(&dir, "torch_params_after")?;
    let mut p_all: Vec<f32> = ppo.policy.actor.params().to_vec();
    p_all.extend(ppo.policy.critic.params());
    p_all.extend(&ppo.policy.std);
    let (dp, _) = max_diff(&p_all, &tp);
    let moved = p_all
        .iter()
        .zip(
            read(&dir, "actor_params")?
                .iter()
                .chain(read(&dir, "critic_params")?.iter())
                .chain(read(&dir, "std")?.iter()),
        )
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let within = p_all
        .iter()
        .zip(&tp)
        .filter(|(a, b)| (*a - *b).abs() <= 1e-5)
        .count();
    println!(
        "| params after the update | | | max {dp:.2e} (largest move {moved:.2e}); {within}/{} within 1e-5 |",
        tp.len()
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}
