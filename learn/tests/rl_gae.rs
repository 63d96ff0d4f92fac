//! GAE, returns, advantage normalisation and the time-out bootstrap against hand-computed values.

use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::runner::OnPolicyRunner;
use mpcrl_learn::rl::storage::{compute_gae, normalize};
use mpcrl_learn::rl::vec_env::{EnvSpec, ObsGroupSpec, StepResult, VecEnv};

#[test]
fn gae_matches_hand_computed_example() {
    // Two envs, three steps, γ = 0.5, λ = 0.5 (γλ = 0.25). Arrays are [T × N], env-major.
    // env 0: r = [1, 2, 3], V = [0.5, 1.0, 1.5], done = [0, 1, 0], V_T = 2.0
    //   t=2: δ = 3 + 0.5·2.0 − 1.5 = 2.5;            A = 2.5;                R = 4.0
    //   t=1: done, δ = 2 + 0 − 1.0 = 1.0;            A = 1.0 + 0 = 1.0;      R = 2.0
    //   t=0: δ = 1 + 0.5·1.0 − 0.5 = 1.0;            A = 1.0 + 0.25·1.0 = 1.25; R = 1.75
    // env 1: r = [0, 0, 1], V = [0, 0, 0], done = [0, 0, 1], V_T = 10 (ignored: done at t=2)
    //   t=2: δ = 1 + 0 − 0 = 1;  A = 1;        R = 1
    //   t=1: δ = 0 + 0.5·0 − 0 = 0; A = 0 + 0.25·1 = 0.25;    R = 0.25
    //   t=0: δ = 0;                A = 0 + 0.25·0.25 = 0.0625; R = 0.0625
    let rewards = [1.0, 0.0, 2.0, 0.0, 3.0, 1.0];
    let values = [0.5, 0.0, 1.0, 0.0, 1.5, 0.0];
    let dones = [0.0, 0.0, 1.0, 0.0, 0.0, 1.0];
    let last = [2.0, 10.0];
    let (ret, adv) = compute_gae(&rewards, &dones, &values, &last, 2, 0.5, 0.5).expect("gae");
    let exp_ret = [1.75, 0.0625, 2.0, 0.25, 4.0, 1.0];
    let exp_adv = [1.25, 0.0625, 1.0, 0.25, 2.5, 1.0];
    for i in 0..6 {
        assert!(
            (ret[i] - exp_ret[i]).abs() < 1e-6,
            "return[{i}] {} vs {}",
            ret[i],
            exp_ret[i]
        );
        assert!(
            (adv[i] - exp_adv[i]).abs() < 1e-6,
            "advantage[{i}] {} vs {}",
            adv[i],
            exp_adv[i]
        );
    }
}

#[test]
fn gae_rejects_mismatched_shapes() {
    let err = compute_gae(&[1.0; 6], &[0.0; 6], &[0.0; 5], &[0.0; 2], 2, 0.9, 0.9);
    assert!(err.is_err());
}

#[test]
fn advantage_normalisation_uses_unbiased_std() {
    // x = [1, 2, 3, 4]: mean 2.5, unbiased var (2.25+0.25+0.25+2.25)/3 = 5/3, std 1.290994.
    let mut x = [1.0f32, 2.0, 3.0, 4.0];
    normalize(&mut x);
    let s = 1.290_994_4f32;
    for (v, raw) in x.iter().zip([1.0f32, 2.0, 3.0, 4.0]) {
        assert!((v - (raw - 2.5) / s).abs() < 1e-6);
    }
}

/// A one-env task whose episodes last one step: odd steps time out, even steps terminate;
/// reward 1 every step, observation constant.
struct Flip {
    spec: EnvSpec,
    obs: Vec<f32>,
    k: u32,
    reward: [f32; 1],
    term: [bool; 1],
    trunc: [bool; 1],
}

impl VecEnv for Flip {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset_all(&mut self, _seed: u64) {
        self.k = 0;
    }
    fn observations(&self, _group: &str) -> Option<&[f32]> {
        Some(&self.obs)
    }
    fn step(&mut self, _actions: &[f32]) -> StepResult<'_> {
        self.k += 1;
        self.reward = [1.0];
        self.term = [self.k % 2 == 0];
        self.trunc = [self.k % 2 == 1];
        StepResult {
            rewards: &self.reward,
            terminated: &self.term,
            truncated: &self.trunc,
        }
    }
}

#[test]
fn time_outs_bootstrap_with_the_value_acted_on() {
    let group = |name: &str| ObsGroupSpec {
        name: name.to_string(),
        dim: 2,
        terms: vec![("x".to_string(), 2)],
    };
    let mut env = Flip {
        spec: EnvSpec {
            num_envs: 1,
            action_dim: 1,
            obs_groups: vec![group("actor"), group("critic")],
            step_dt_secs: 0.1,
            max_episode_steps: 1,
        },
        obs: vec![0.3, -0.7],
        k: 0,
        reward: [0.0],
        term: [false],
        trunc: [false],
    };
    let mut cfg = PpoConfig::default();
    cfg.num_steps_per_env = 4;
    cfg.algorithm.num_mini_batches = 1;
    cfg.actor.hidden_dims = vec![4];
    cfg.critic.hidden_dims = vec![4];
    let mut runner = OnPolicyRunner::new(&env.spec.clone(), cfg, 5).expect("runner");
    let value_before = runner.policy().evaluate(&[0.3, -0.7], 1).expect("value")[0];
    runner.learn_iteration(&mut env).expect("iteration");
    let s = runner.storage();
    // Steps 1 and 3 time out: r = 1 + 0.99·V(s); steps 2 and 4 terminate: r = 1.
    assert_eq!(s.values, vec![value_before; 4]);
    assert_eq!(s.rewards[0], 1.0 + 0.99 * value_before);
    assert_eq!(s.rewards[1], 1.0);
    assert_eq!(s.rewards[2], 1.0 + 0.99 * value_before);
    assert_eq!(s.rewards[3], 1.0);
    assert_eq!(s.dones, vec![1.0; 4]);
    // Every episode is done, so the return is the (bootstrapped) reward itself.
    assert_eq!(s.returns, s.rewards);
    assert_eq!(runner.episodes().rewards.len(), 4);
}
