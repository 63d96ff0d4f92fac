//! Hand-written backward passes against central finite differences of an independent f64
//! re-implementation (written here from the formulas, not calling the crate's forward).
//!
//! Tolerance: for every parameter, `|analytic − fd| ≤ 1e-4 · max_j |fd_j| + 1e-6` where the
//! max runs over the parameters of the same layer (or group). The analytic gradient is f32,
//! the reference f64 with step h = 1e-6, so the measured error is ≤ 4e-7 relative; 1e-4 leaves
//! room for f32 accumulation over the batch but catches any wrong term (those are O(1)).

use mpcrl_learn::rl::config::PpoConfig;
use mpcrl_learn::rl::nn::{Activation, Mlp, MlpShape, Network};
use mpcrl_learn::rl::ppo::{ActorCritic, MiniBatch};
use mpcrl_learn::rl::rng::Rng;

fn act64(a: Activation, x: f64) -> f64 {
    match a {
        Activation::Elu => {
            if x > 0.0 {
                x
            } else {
                x.exp() - 1.0
            }
        }
        Activation::Relu => x.max(0.0),
        Activation::Tanh => x.tanh(),
        Activation::Identity => x,
    }
}

/// f64 MLP forward from the documented layout: per layer W `[in × out]` row-major then b.
fn mlp64(shape: &MlpShape, p: &[f64], x: &[f64], batch: usize) -> Vec<f64> {
    let mut dims = vec![shape.input_dim];
    dims.extend(&shape.hidden_dims);
    dims.push(shape.output_dim);
    let mut cur = x.to_vec();
    let mut off = 0;
    let nl = dims.len() - 1;
    for l in 0..nl {
        let (i_d, o_d) = (dims[l], dims[l + 1]);
        let w = &p[off..off + i_d * o_d];
        let b = &p[off + i_d * o_d..off + i_d * o_d + o_d];
        off += i_d * o_d + o_d;
        let mut next = vec![0.0; batch * o_d];
        for r in 0..batch {
            for o in 0..o_d {
                let mut s = b[o];
                for i in 0..i_d {
                    s += cur[r * i_d + i] * w[i * o_d + o];
                }
                next[r * o_d + o] = if l + 1 < nl {
                    act64(shape.activation, s)
                } else {
                    s
                };
            }
        }
        cur = next;
    }
    cur
}

fn assert_close(what: &str, analytic: &[f32], fd: &[f64]) {
    let scale = fd.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut worst = 0.0f64;
    for (j, (&a, &f)) in analytic.iter().zip(fd).enumerate() {
        let err = (a as f64 - f).abs();
        worst = worst.max(err / (scale + 1e-12));
        assert!(
            err <= 1e-4 * scale + 1e-6,
            "{what}[{j}]: analytic {a} vs finite difference {f} (scale {scale})"
        );
    }
    println!(
        "{what}: {} params, max |grad| {scale:.3e}, worst error / max {worst:.2e}",
        fd.len()
    );
}

fn randn(rng: &mut Rng, n: usize, s: f32) -> Vec<f32> {
    (0..n).map(|_| rng.normal_f32() * s).collect()
}

#[test]
fn mlp_every_layer_matches_finite_differences() {
    let batch = 7;
    for act in [
        Activation::Elu,
        Activation::Tanh,
        Activation::Relu,
        Activation::Identity,
    ] {
        let mut rng = Rng::seed_from_u64(3);
        let shape = MlpShape {
            input_dim: 5,
            hidden_dims: vec![6, 4],
            output_dim: 3,
            activation: act,
        };
        let mut mlp = Mlp::new(shape.clone(), &mut rng);
        let x = randn(&mut rng, batch * 5, 1.0);
        let c = randn(&mut rng, batch * 3, 1.0);
        // L = Σ c ⊙ y, so ∂L/∂y = c.
        let mut grads = vec![0.0f32; mlp.params().len()];
        let y = mlp.forward_train(&x, batch).expect("forward").to_vec();
        let p64: Vec<f64> = mlp.params().iter().map(|&v| v as f64).collect();
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        let y64 = mlp64(&shape, &p64, &x64, batch);
        for (a, b) in y.iter().zip(&y64) {
            assert!((*a as f64 - b).abs() < 1e-5, "forward {a} vs {b}");
        }
        mlp.backward(&c, &mut grads).expect("backward");
        let loss = |p: &[f64]| -> f64 {
            mlp64(&shape, p, &x64, batch)
                .iter()
                .zip(&c)
                .map(|(y, &c)| y * c as f64)
                .sum()
        };
        let h = 1e-6;
        for (l, lay) in mlp.layers().iter().enumerate() {
            for (part, start, len) in [
                ("W", lay.w_offset, lay.in_dim * lay.out_dim),
                ("b", lay.b_offset, lay.out_dim),
            ] {
                let mut fd = Vec::with_capacity(len);
                for j in start..start + len {
                    let mut pp = p64.clone();
                    pp[j] += h;
                    let lp = loss(&pp);
                    pp[j] -= 2.0 * h;
                    let lm = loss(&pp);
                    fd.push((lp - lm) / (2.0 * h));
                }
                assert_close(
                    &format!("{act:?} layer {l} {part}"),
                    &grads[start..start + len],
                    &fd,
                );
            }
        }
    }
}

struct Batch {
    ao: Vec<f32>,
    co: Vec<f32>,
    act: Vec<f32>,
    old_lp: Vec<f32>,
    old_mu: Vec<f32>,
    old_sigma: Vec<f32>,
    v_old: Vec<f32>,
    ret: Vec<f32>,
    adv: Vec<f32>,
}

const HALF_LN_TAU: f64 = 0.918_938_533_204_672_7;

/// f64 PPO loss from rsl_rl's formulas: clipped surrogate, clipped value loss, entropy bonus.
fn ppo_loss64(
    ac: &ActorCritic,
    actor_p: &[f64],
    critic_p: &[f64],
    std: &[f64],
    b: &Batch,
    n: usize,
    cfg: &PpoConfig,
) -> f64 {
    let a_dim = std.len();
    let ao: Vec<f64> = b.ao.iter().map(|&v| v as f64).collect();
    let co: Vec<f64> = b.co.iter().map(|&v| v as f64).collect();
    let mu = mlp64(ac.actor.shape(), actor_p, &ao, n);
    let v = mlp64(ac.critic.shape(), critic_p, &co, n);
    let eps = cfg.algorithm.clip_param as f64;
    let (mut surr, mut vl) = (0.0, 0.0);
    for i in 0..n {
        let mut lp = 0.0;
        for a in 0..a_dim {
            let z = (b.act[i * a_dim + a] as f64 - mu[i * a_dim + a]) / std[a];
            lp += -0.5 * z * z - std[a].ln() - HALF_LN_TAU;
        }
        let ratio = (lp - b.old_lp[i] as f64).exp();
        let adv = b.adv[i] as f64;
        surr += (-adv * ratio).max(-adv * ratio.clamp(1.0 - eps, 1.0 + eps));
        let ret = b.ret[i] as f64;
        let vo = b.v_old[i] as f64;
        let vc = vo + (v[i] - vo).clamp(-eps, eps);
        vl += ((v[i] - ret).powi(2)).max((vc - ret).powi(2));
    }
    let entropy: f64 = std.iter().map(|s| 0.5 + HALF_LN_TAU + s.ln()).sum();
    surr / n as f64 + cfg.algorithm.value_loss_coef as f64 * vl / n as f64
        - cfg.algorithm.entropy_coef as f64 * entropy
}

#[test]
fn ppo_loss_gradient_end_to_end_matches_finite_differences() {
    let mut cfg = PpoConfig::default();
    cfg.actor.hidden_dims = vec![8, 6];
    cfg.critic.hidden_dims = vec![7];
    cfg.actor.init_noise_std = 0.7;
    cfg.algorithm.entropy_coef = 0.05;
    cfg.algorithm.value_loss_coef = 0.8;
    let (n, da, dc, a_dim) = (16, 4, 6, 3);
    let mut rng = Rng::seed_from_u64(11);
    let mut ac = ActorCritic::new(&cfg, da, dc, a_dim, &mut rng);
    ac.std = vec![0.7, 1.3, 0.4];
    let ao = randn(&mut rng, n * da, 1.0);
    let co = randn(&mut rng, n * dc, 1.0);
    let mut mu = Vec::new();
    ac.actor.forward(&ao, n, &mut mu).expect("actor");
    let mut v = Vec::new();
    ac.critic.forward(&co, n, &mut v).expect("critic");
    let act: Vec<f32> = (0..n * a_dim)
        .map(|j| mu[j] + ac.std[j % a_dim] * rng.normal_f32())
        .collect();
    // Old log-probs shifted by U(−0.5, 0.5) so that about half the ratios leave [0.8, 1.2].
    let old_lp: Vec<f32> = (0..n)
        .map(|i| {
            let mut lp = 0.0f32;
            for a in 0..a_dim {
                let z = (act[i * a_dim + a] - mu[i * a_dim + a]) / ac.std[a];
                lp += -0.5 * z * z - ac.std[a].ln() - HALF_LN_TAU as f32;
            }
            lp + rng.uniform_range_f32(-0.5, 0.5)
        })
        .collect();
    // Old values off by U(−0.5, 0.5) so that the value clip (ε = 0.2) is active for some.
    let v_old: Vec<f32> = v
        .iter()
        .map(|&x| x + rng.uniform_range_f32(-0.5, 0.5))
        .collect();
    let b = Batch {
        ao,
        co,
        act,
        old_lp,
        old_mu: mu.clone(),
        old_sigma: (0..n * a_dim).map(|j| ac.std[j % a_dim]).collect(),
        v_old,
        ret: randn(&mut rng, n, 1.0),
        adv: randn(&mut rng, n, 1.0),
    };
    // The test must exercise both branches of both clips.
    let eps = cfg.algorithm.clip_param;
    let clipped_ratios = (0..n)
        .filter(|&i| {
            let mut lp = 0.0f32;
            for a in 0..a_dim {
                let z = (b.act[i * a_dim + a] - mu[i * a_dim + a]) / ac.std[a];
                lp += -0.5 * z * z - ac.std[a].ln() - HALF_LN_TAU as f32;
            }
            ((lp - b.old_lp[i]).exp() - 1.0).abs() > eps
        })
        .count();
    let clipped_values = (0..n).filter(|&i| (v[i] - b.v_old[i]).abs() > eps).count();
    assert!(
        clipped_ratios > 0 && clipped_ratios < n,
        "ratios outside the clip: {clipped_ratios}/{n}"
    );
    assert!(
        clipped_values > 0 && clipped_values < n,
        "values outside the clip: {clipped_values}/{n}"
    );
    let mb = MiniBatch {
        size: n,
        actor_obs: &b.ao,
        critic_obs: &b.co,
        actions: &b.act,
        old_log_probs: &b.old_lp,
        old_mu: &b.old_mu,
        old_sigma: &b.old_sigma,
        target_values: &b.v_old,
        returns: &b.ret,
        advantages: &b.adv,
        kl_rows: n,
    };
    let mut grads = ac.zero_grads();
    let terms = ac
        .loss_and_grad(&mb, &cfg.algorithm, &mut grads)
        .expect("loss");
    let ap: Vec<f64> = ac.actor.params().iter().map(|&x| x as f64).collect();
    let cp: Vec<f64> = ac.critic.params().iter().map(|&x| x as f64).collect();
    let sp: Vec<f64> = ac.std.iter().map(|&x| x as f64).collect();
    let l0 = ppo_loss64(&ac, &ap, &cp, &sp, &b, n, &cfg);
    assert!(
        (terms.total as f64 - l0).abs() < 1e-4 * l0.abs().max(1.0),
        "loss {} vs reference {l0}",
        terms.total
    );
    let h = 1e-6;
    let fd = |which: usize, j: usize| -> f64 {
        let (mut a, mut c, mut s) = (ap.clone(), cp.clone(), sp.clone());
        let target = match which {
            0 => &mut a,
            1 => &mut c,
            _ => &mut s,
        };
        target[j] += h;
        let lp = ppo_loss64(&ac, &a, &c, &s, &b, n, &cfg);
        let target = match which {
            0 => &mut a,
            1 => &mut c,
            _ => &mut s,
        };
        target[j] -= 2.0 * h;
        let lm = ppo_loss64(&ac, &a, &c, &s, &b, n, &cfg);
        (lp - lm) / (2.0 * h)
    };
    for (name, which, net) in [("actor", 0usize, &ac.actor), ("critic", 1, &ac.critic)] {
        let g = if which == 0 {
            &grads.actor
        } else {
            &grads.critic
        };
        for (l, lay) in net.layers().iter().enumerate() {
            let len = lay.in_dim * lay.out_dim + lay.out_dim;
            let fdv: Vec<f64> = (lay.w_offset..lay.w_offset + len)
                .map(|j| fd(which, j))
                .collect();
            assert_close(
                &format!("ppo {name} layer {l}"),
                &g[lay.w_offset..lay.w_offset + len],
                &fdv,
            );
        }
    }
    let fds: Vec<f64> = (0..a_dim).map(|j| fd(2, j)).collect();
    assert_close("ppo std", &grads.std, &fds);
}
