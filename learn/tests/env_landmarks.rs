//! Landmark rewards on a hand-built plan history: landmark positions and times, the tapered
//! weights, plan mode and time-aligned mode, against values computed by hand in the comments.
use mpcrl_learn::env::config::*;
use mpcrl_learn::env::plan::{Landmarks, PlanHistory, PlanQuantity, PlanRecord};
use mpcrl_learn::env::rewards::{RewardContext, RewardManager, term_value};
use mpcrl_learn::env::state::{FootHistory, JointInfo, RobotFrame};
use mpcrl_learn::env::term_map::TermMap;

const DT: f32 = 0.07;
const N: usize = 10;

fn landmarks() -> Landmarks {
    let m = MpcTermConfig::default();
    Landmarks {
        fractions: m.landmark_fractions,
        alphas: m.landmark_alphas,
    }
}

/// A plan whose stage j predicts `f(stage time)` for every quantity.
fn plan(solved_at: f64, f: impl Fn(f64) -> [f32; 3]) -> PlanRecord {
    let xs: Vec<[f32; 3]> = (0..N)
        .map(|j| f(solved_at + (j as f64 + 1.0) * DT as f64))
        .collect();
    PlanRecord {
        solved_at_secs: solved_at,
        dt_secs: DT,
        com_m: xs.clone(),
        vel_m_s: xs.clone(),
        ang_mom: xs.clone(),
        ang_mom_rate: PlanRecord::rates_from(&xs, DT),
        foot_forces_n: (0..N)
            .map(|j| [[j as f32, 0.0, 100.0], [0.0, j as f32, 200.0]])
            .collect(),
        landing_targets_m: [Some([0.3, 0.1, 0.0]), None],
    }
}

struct Fixture {
    frame: RobotFrame,
    feet: [FootHistory; 2],
    joints: JointInfo,
    lm: Landmarks,
}

impl Fixture {
    fn new() -> Self {
        let mut frame = RobotFrame::default();
        frame.base_quat_xyzw = [0.0, 0.0, 0.0, 1.0];
        Self {
            frame,
            feet: [FootHistory::default(); 2],
            joints: JointInfo::default(),
            lm: landmarks(),
        }
    }
    fn ctx<'a>(&'a self, plans: &'a PlanHistory, mode: LandmarkMode, t: f64) -> RewardContext<'a> {
        RewardContext {
            frame: &self.frame,
            feet: &self.feet,
            joints: &self.joints,
            command: [0.5, 0.0, 0.0],
            phase_rad: 0.3,
            action: &[],
            prev_action: &[],
            prev_ang_mom: [0.0; 3],
            step_dt_secs: 0.02,
            t_secs: t,
            plans: Some(plans),
            mode,
            landmarks: &self.lm,
            inertia_inv: [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.25]],
            ground_z_m: 0.0,
        }
    }
}

fn close(a: f32, b: f32, tol: f32) {
    assert!((a - b).abs() <= tol * (1.0 + b.abs()), "{a} vs {b}");
}

#[test]
fn landmark_positions_and_times_for_n10() {
    let lm = landmarks();
    // s_ℓ = f_ℓ·(N−1) = (0, 2.25, 4.5, 6.75, 9); τ_ℓ = (s_ℓ + 1)·0.07.
    assert_eq!(lm.stage_positions(N), vec![0.0, 2.25, 4.5, 6.75, 9.0]);
    let t = lm.lead_times_secs(N, DT);
    for (a, b) in t.iter().zip([0.07, 0.2275, 0.385, 0.5425, 0.70]) {
        close(*a, b, 1e-6);
    }
    // The tapered weights sum to one.
    close(lm.alphas.iter().sum(), 1.0, 1e-6);
}

#[test]
fn plan_sampling_interpolates_and_clamps() {
    let p = plan(0.0, |t| [t as f32, 0.0, 0.0]);
    // Stage j ↔ time (j+1)·dt: s = 2.25 → 3.25·0.07 = 0.2275.
    close(p.sample(PlanQuantity::Com, 2.25)[0], 0.2275, 1e-6);
    close(p.sample(PlanQuantity::Com, -3.0)[0], 0.07, 1e-6);
    close(p.sample(PlanQuantity::Com, 9.0)[0], 0.70, 1e-6);
    close(p.sample(PlanQuantity::Com, 42.0)[0], 0.70, 1e-6);
    // k̂̇ by forward differences, last repeated: d/dt of t is 1.
    close(p.ang_mom_rate[0][0], 1.0, 1e-4);
    close(p.ang_mom_rate[N - 1][0], 1.0, 1e-4);
}

#[test]
fn plan_mode_mpc_com_matches_hand_value() {
    let mut fx = Fixture::new();
    // Latest plan: ĉ_j = (0.01·j, 0, 1) with j the stage (time = (j+1)·dt after the solve).
    let mut h = PlanHistory::new(8);
    h.push(plan(0.0, |_| [9.0, 9.0, 9.0])); // an older plan: plan mode must ignore it
    let mut p = plan(0.1, |_| [0.0; 3]);
    p.com_m = (0..N).map(|j| [0.01 * j as f32, 0.0, 1.0]).collect();
    h.push(p);
    fx.frame.com_m = [0.0, 0.0, 1.0];
    // e_ℓ² = (0.01·s_ℓ)² = (0, 5.0625e-4, 2.025e-3, 4.55625e-3, 8.1e-3)
    // Σ α e² = 0.25·5.0625e-4 + 0.15·2.025e-3 + 0.07·4.55625e-3 + 0.03·8.1e-3 = 9.9225e-4
    let term = RewardTerm::MpcCom(LandmarkExpParams { w: 1.0 });
    let mut scratch = Vec::new();
    let v = term_value(&term, &fx.ctx(&h, LandmarkMode::Plan, 0.12), &mut scratch);
    close(v, (-9.9225e-4f32).exp(), 1e-6);
    // w = 4 scales the exponent.
    let term = RewardTerm::MpcCom(LandmarkExpParams { w: 4.0 });
    let v = term_value(&term, &fx.ctx(&h, LandmarkMode::Plan, 0.12), &mut scratch);
    close(v, (-4.0 * 9.9225e-4f32).exp(), 1e-6);
}

#[test]
fn time_aligned_mode_uses_the_plan_solved_one_lead_earlier() {
    // Plans solved every 0.1 s at t_s = 0.0 … 0.7; plan t_s predicts x(t) = 1000·t_s + t,
    // so a target reveals which plan it came from and when it was evaluated.
    let mut h = PlanHistory::new(8);
    for i in 0..8 {
        let ts = i as f64 * 0.1;
        h.push(plan(ts, move |t| [(1000.0 * ts + t) as f32, 0.0, 0.0]));
    }
    let mut out = Vec::new();
    h.landmark_targets(
        LandmarkMode::TimeAligned,
        &landmarks(),
        PlanQuantity::Com,
        0.75,
        &mut out,
    );
    // t − τ_ℓ = 0.68, 0.5225, 0.365, 0.2075, 0.05 → plans 0.6, 0.5, 0.3, 0.2, 0.0, each
    // evaluated at t = 0.75 except the oldest, whose horizon ends at 0.70 (clamped).
    let want = [600.75, 500.75, 300.75, 200.75, 0.70];
    assert_eq!(out.len(), 5);
    for ((a, t), (w, alpha)) in out
        .iter()
        .zip(want.iter().zip([0.5, 0.25, 0.15, 0.07, 0.03]))
    {
        close(t[0], *w, 1e-6);
        close(*a, alpha, 1e-7);
    }
    // Plan mode at the same time reads only the latest plan (t_s = 0.7) at fixed fractions:
    // 700 + 0.7 + (s_ℓ + 1)·0.07.
    h.landmark_targets(
        LandmarkMode::Plan,
        &landmarks(),
        PlanQuantity::Com,
        0.75,
        &mut out,
    );
    for ((_, t), s) in out.iter().zip([0.0f32, 2.25, 4.5, 6.75, 9.0]) {
        close(t[0], 700.7 + (s + 1.0) * 0.07, 1e-6);
    }
}

#[test]
fn time_aligned_reward_value_by_hand() {
    // Plans at 0.0 … 0.7 all predict the same straight line x(t) = t, except that the plan
    // solved at 0.5 is 0.1 m off. At t = 0.75 the realised x is 0.75: only landmark ℓ=1
    // (plan 0.5) has an error, 0.1 m → Σ α e² = 0.25 · 0.01 = 0.0025; w_v = 4.
    let mut h = PlanHistory::new(8);
    for i in 0..8 {
        let ts = i as f64 * 0.1;
        let off = if i == 5 { 0.1 } else { 0.0 };
        h.push(plan(ts, move |t| [(t + off) as f32, 0.0, 0.0]));
    }
    let mut fx = Fixture::new();
    fx.frame.com_vel_m_s = [0.75, 0.0, 0.0];
    let term = RewardTerm::MpcLinVel(LandmarkExpParams { w: 4.0 });
    let mut s = Vec::new();
    let v = term_value(&term, &fx.ctx(&h, LandmarkMode::TimeAligned, 0.75), &mut s);
    // The oldest plan's clamped target is 0.70, 0.05 off too: + 0.03 · 0.0025.
    close(v, (-4.0f32 * (0.25 * 0.01 + 0.03 * 0.0025)).exp(), 1e-5);
}

#[test]
fn time_aligned_falls_back_to_the_oldest_plan_while_filling() {
    let mut h = PlanHistory::new(8);
    h.push(plan(0.5, |t| [t as f32, 0.0, 0.0]));
    let mut out = Vec::new();
    h.landmark_targets(
        LandmarkMode::TimeAligned,
        &landmarks(),
        PlanQuantity::Com,
        0.52,
        &mut out,
    );
    // Only one plan: every landmark reads it at t = 0.52, before its first knot → x̂₁ = 0.57.
    assert_eq!(out.len(), 5);
    for (_, t) in &out {
        close(t[0], 0.57, 1e-6);
    }
    // Empty history: no targets and a zero reward (no plan yet after a reset).
    let empty = PlanHistory::new(8);
    empty.landmark_targets(
        LandmarkMode::TimeAligned,
        &landmarks(),
        PlanQuantity::Com,
        0.5,
        &mut out,
    );
    assert!(out.is_empty());
    let fx = Fixture::new();
    let v = term_value(
        &RewardTerm::MpcCom(LandmarkExpParams::default()),
        &fx.ctx(&empty, LandmarkMode::Plan, 0.5),
        &mut out,
    );
    assert_eq!(v, 0.0);
}

#[test]
fn history_keeps_the_last_p_plans() {
    let mut h = PlanHistory::new(3);
    for i in 0..5 {
        h.push(plan(i as f64, |_| [0.0; 3]));
    }
    let times: Vec<f64> = h.iter().map(|p| p.solved_at_secs).collect();
    assert_eq!(times, vec![2.0, 3.0, 4.0]);
    // Default P covers one horizon: ⌈0.7 s / (5 · 0.02 s)⌉ + 1 = 8.
    assert_eq!(MpcTermConfig::default().plan_history_len(0.02), 8);
}

#[test]
fn mpc_grf_and_ang_mom_by_hand() {
    let mut fx = Fixture::new();
    let mut h = PlanHistory::new(8);
    h.push(plan(0.0, |t| [0.0, 0.0, t as f32]));
    // Stage-0 forces: left (0, 0, 100), right (0, 0, 200). Measured: left (3, 0, 104),
    // right (0, 0, 200) → Σ (f − f̂)² = 9 + 16 = 25 → −√(25/6).
    fx.frame.feet[0].force_n = [3.0, 0.0, 104.0];
    fx.frame.feet[1].force_n = [0.0, 0.0, 200.0];
    let mut s = Vec::new();
    let v = term_value(
        &RewardTerm::MpcGrf(NoParams {}),
        &fx.ctx(&h, LandmarkMode::Plan, 0.05),
        &mut s,
    );
    close(v, -(25.0f32 / 6.0).sqrt(), 1e-6);
    // Time-aligned at t = 0.15 reads stage ⌊0.15/0.07⌋ = 2: left (2, 0, 100), right (0, 2, 200)
    // → (1² + 4²) + 2² = 21.
    let v = term_value(
        &RewardTerm::MpcGrf(NoParams {}),
        &fx.ctx(&h, LandmarkMode::TimeAligned, 0.15),
        &mut s,
    );
    close(v, -(21.0f32 / 6.0).sqrt(), 1e-6);

    // mpc_ang_mom: k̂_z(stage time) = t, k̂̇ = (0, 0, 1). Realised k = (0, 0, 0.1) with
    // k_prev = 0 → k̇ = (0, 0, 5) at dt 0.02.
    fx.frame.ang_mom_kgm2_s = [0.0, 0.0, 0.1];
    let term = RewardTerm::MpcAngMom(MpcAngMomParams::default());
    let v = term_value(&term, &fx.ctx(&h, LandmarkMode::Plan, 0.05), &mut s);
    // Landmark k̂_z = (s+1)·0.07 = 0.07, 0.2275, 0.385, 0.5425, 0.70.
    let kz = [0.07f32, 0.2275, 0.385, 0.5425, 0.70];
    let alpha = [0.5f32, 0.25, 0.15, 0.07, 0.03];
    let e_k: f32 = kz
        .iter()
        .zip(alpha)
        .map(|(k, a)| a * (0.1 - k).powi(2))
        .sum();
    // k̇ error: q_z = 0.05, (5 − 1)² = 16 on every landmark (Σα = 1).
    let e_kd = 0.05 * 16.0;
    close(v, -(1.0 * e_k + 0.01 * e_kd), 1e-5);
}

#[test]
fn mpc_foot_scores_swinging_feet_against_landing_targets() {
    let mut fx = Fixture::new();
    let mut h = PlanHistory::new(8);
    h.push(plan(0.0, |_| [0.0; 3]));
    // φ = 0.3: sin(φ+π) < 0 → left in stance, sin φ > 0 → right swinging. The right foot has
    // no landing target in this plan → no active foot → 1.
    let mut s = Vec::new();
    let term = RewardTerm::MpcFoot(SigmaParams { sigma: 0.2 });
    assert_eq!(
        term_value(&term, &fx.ctx(&h, LandmarkMode::Plan, 0.0), &mut s),
        1.0
    );
    // Give the right foot a target 0.1 m away: exp(−0.01/0.04).
    h = PlanHistory::new(8);
    let mut p = plan(0.0, |_| [0.0; 3]);
    p.landing_targets_m = [None, Some([0.1, 0.0, 0.0])];
    h.push(p);
    fx.frame.feet[1].pos_m = [0.0, 0.0, 0.05];
    close(
        term_value(&term, &fx.ctx(&h, LandmarkMode::Plan, 0.0), &mut s),
        (-0.25f32).exp(),
        1e-6,
    );
}

#[test]
fn manager_scales_by_weight_and_dt_keeps_raw_values_and_logs_episode_sums() {
    let mut rewards = TermMap::new();
    rewards.insert(
        "alive",
        RewardEntry {
            weight: 2.0,
            term: RewardTerm::Alive(NoParams {}),
        },
    );
    rewards.insert(
        "off",
        RewardEntry {
            weight: 0.0,
            term: RewardTerm::Alive(NoParams {}),
        },
    );
    let mut m = RewardManager::new(&rewards, 2);
    let fx = Fixture::new();
    let h = PlanHistory::new(1);
    let ctx = fx.ctx(&h, LandmarkMode::Plan, 0.0);
    // 1 · 2 · 0.02 + 1 · 0 · 0.02.
    close(m.compute_env(0, &ctx), 0.04, 1e-7);
    // The zero-weight term's raw slot is still written.
    assert_eq!(m.table().raw_value(0, 1), Some(1.0));
    assert!(m.set_weight("off", -1.0));
    assert!(!m.set_weight("nope", 1.0));
    close(m.compute_env(0, &ctx), 0.04 - 0.02, 1e-7);
    assert_eq!(m.table().weights, vec![2.0, -1.0]);
    // Episode of 2 steps = 0.04 s: sums 0.08 and −0.02 → per second 2.0 and −0.5.
    m.end_episode(0, 0.04);
    let mut log = Vec::new();
    m.drain_log(&mut log);
    assert_eq!(log[0].0, "Episode_Reward/alive");
    close(log[0].1 as f32, 2.0, 1e-5);
    close(log[1].1 as f32, -0.5, 1e-5);
    log.clear();
    m.drain_log(&mut log);
    assert!(log.is_empty(), "drained");
}
