//! Checkpoints: a run saved after 3 iterations and resumed in a fresh process-like setting
//! (new runner, new env object) continues bit-identically to an uninterrupted 6-iteration run:
//! every parameter, optimiser moment, normaliser statistic and per-iteration metric equal.

use mpcrl_learn::rl::checkpoint::{Checkpoint, checkpoint_file_name};
use mpcrl_learn::rl::classic::CartPole;
use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::nn::Network;
use mpcrl_learn::rl::runner::{IterationMetrics, OnPolicyRunner};
use mpcrl_learn::rl::vec_env::VecEnv;

fn config() -> PpoConfig {
    let mut c = PpoConfig::default();
    c.num_steps_per_env = 16;
    c.actor.hidden_dims = vec![16, 16];
    c.critic.hidden_dims = vec![16];
    c.actor.obs_normalization = true;
    c.critic.obs_normalization = true;
    c
}

/// Everything learned, as bit patterns.
fn fingerprint(r: &OnPolicyRunner) -> Vec<u32> {
    let p = r.policy();
    let mut v: Vec<u32> = p.actor.params().iter().map(|x| x.to_bits()).collect();
    v.extend(p.critic.params().iter().map(|x| x.to_bits()));
    v.extend(p.std.iter().map(|x| x.to_bits()));
    v.extend(r.ppo().optimizer.m.iter().map(|x| x.to_bits()));
    v.extend(r.ppo().optimizer.v.iter().map(|x| x.to_bits()));
    for n in [&p.actor_normalizer, &p.critic_normalizer]
        .into_iter()
        .flatten()
    {
        v.extend(n.mean.iter().map(|x| x.to_bits()));
        v.extend(n.var.iter().map(|x| x.to_bits()));
    }
    v.push(r.learning_rate().to_bits());
    v
}

/// Metrics without the wall-clock fields.
fn comparable(m: &IterationMetrics) -> String {
    let mut m = m.clone();
    m.collection_secs = 0.0;
    m.env_step_secs = 0.0;
    m.learn_secs = 0.0;
    m.steps_per_sec = 0.0;
    format!("{m:?}")
}

#[test]
fn resume_continues_bit_identically() {
    let dir = std::env::temp_dir().join(format!("mpcrl-rl-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");

    let mut env_a = CartPole::new(16, 60);
    let mut a = OnPolicyRunner::new(env_a.spec(), config(), 9).expect("runner");
    let mut metrics_a = Vec::new();
    for _ in 0..6 {
        metrics_a.push(comparable(
            &a.learn_iteration(&mut env_a).expect("iteration"),
        ));
    }

    let mut env_b = CartPole::new(16, 60);
    let mut b = OnPolicyRunner::new(env_b.spec(), config(), 9).expect("runner");
    for _ in 0..3 {
        b.learn_iteration(&mut env_b).expect("iteration");
    }
    let path = dir.join(checkpoint_file_name(b.iteration()));
    assert!(path.ends_with("model_3.pt"));
    b.save_checkpoint(&path, Some(&env_b)).expect("save");
    drop(b);
    drop(env_b);

    // A fresh env in a different state (other reset seed) is overwritten by the saved one.
    let mut env_c = CartPole::new(16, 60);
    env_c.reset_all(777);
    let mut c = OnPolicyRunner::load_checkpoint(&path, &env_c.spec().clone(), Some(&mut env_c))
        .expect("load");
    assert_eq!(c.iteration(), 3);
    let mut metrics_c = Vec::new();
    for _ in 0..3 {
        metrics_c.push(comparable(
            &c.learn_iteration(&mut env_c).expect("iteration"),
        ));
    }
    assert_eq!(metrics_c, metrics_a[3..].to_vec());
    assert_eq!(fingerprint(&c), fingerprint(&a), "resumed run diverged");

    // Same seed, uninterrupted, twice: identical too (determinism).
    let mut env_d = CartPole::new(16, 60);
    let mut d = OnPolicyRunner::new(env_d.spec(), config(), 9).expect("runner");
    for _ in 0..6 {
        d.learn_iteration(&mut env_d).expect("iteration");
    }
    assert_eq!(fingerprint(&d), fingerprint(&a));
    // A different seed gives a different run (the fingerprint is sensitive).
    let mut env_e = CartPole::new(16, 60);
    let mut e = OnPolicyRunner::new(env_e.spec(), config(), 10).expect("runner");
    e.learn_iteration(&mut env_e).expect("iteration");
    assert_ne!(fingerprint(&e), fingerprint(&a));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_checkpoint_files_are_clear_errors() {
    let dir = std::env::temp_dir().join(format!("mpcrl-rl-ckpt-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let env = CartPole::new(4, 50);
    let r = OnPolicyRunner::new(env.spec(), config(), 1).expect("runner");
    let good = dir.join("model_0.pt");
    r.save_checkpoint(&good, Some(&env)).expect("save");
    let bytes = std::fs::read(&good).expect("read");

    let not_ours = dir.join("not_ours.pt");
    std::fs::write(&not_ours, b"\x80\x02PK pickle bytes....").expect("write");
    let e = Checkpoint::read(&not_ours).expect_err("magic");
    assert!(e.to_string().contains("magic"), "{e}");

    let truncated = dir.join("truncated.pt");
    std::fs::write(&truncated, &bytes[..bytes.len() - 10]).expect("write");
    let e = Checkpoint::read(&truncated).expect_err("truncated");
    assert!(e.to_string().contains("truncated"), "{e}");

    // Another env count is rejected, naming both shapes.
    let other = CartPole::new(8, 50);
    let e = OnPolicyRunner::load_checkpoint(&good, other.spec(), None).expect_err("shape");
    assert!(e.to_string().contains("4 envs"), "{e}");

    // Without an env the policy still loads (play/export), and equals the saved one.
    let loaded = OnPolicyRunner::load_checkpoint(&good, env.spec(), None).expect("load");
    assert_eq!(fingerprint(&loaded), fingerprint(&r));
    std::fs::remove_dir_all(&dir).ok();
}
