//! The reward manager and every term's math (spec §4).
//!
//! Scaling convention (mjlab): the step reward is `Σ_i value_i × weight_i × step_dt`. The
//! manager keeps, per env and term, the **raw** value (`TermTable::raw`, before weight and
//! dt) and, separately, the weights (`TermTable::weights`), which the app may change between
//! steps (`RewardManager::set_weight`). A term's slot is written every step, also when its
//! weight is 0. Episode sums of `value × weight × dt` are logged as `Episode_Reward/<term>`
//! (mean over the episodes that ended, divided by the episode length in seconds as mjlab).
use super::config::{GaitReferenceParams, LandmarkMode, RewardEntry, RewardTerm};
use super::gait::{command_speed, desired_stance, mpc_swing};
use super::math::{norm_sq, quat_rotate_inv};
use super::plan::{Landmarks, PlanHistory, PlanQuantity, weighted_landmark_error};
use super::state::{FootHistory, JointInfo, RobotFrame};
use super::term_map::TermMap;

/// Everything a reward term reads for one env at one step.
#[derive(Debug, Clone, Copy)]
pub struct RewardContext<'a> {
    /// The robot now.
    pub frame: &'a RobotFrame,
    /// Per-foot history (left, right).
    pub feet: &'a [FootHistory; 2],
    /// Joint names, defaults, limits.
    pub joints: &'a JointInfo,
    /// Body-frame command (v_x, v_y, ω_z).
    pub command: [f32; 3],
    /// Gait phase φ.
    pub phase_rad: f32,
    /// This step's raw action and the previous one.
    pub action: &'a [f32],
    /// The previous raw action.
    pub prev_action: &'a [f32],
    /// Centroidal angular momentum at the previous step (for k̇).
    pub prev_ang_mom: [f32; 3],
    /// Seconds per policy step.
    pub step_dt_secs: f32,
    /// Env time [s].
    pub t_secs: f64,
    /// The env's MPC plans (None without an MPC).
    pub plans: Option<&'a PlanHistory>,
    /// Landmark matching mode.
    pub mode: LandmarkMode,
    /// Landmark fractions and α.
    pub landmarks: &'a Landmarks,
    /// Ī⁻¹ of the MPC model (for `mpc_ang_vel`), row-major.
    pub inertia_inv: [[f32; 3]; 3],
    /// Ground height [m].
    pub ground_z_m: f32,
}

fn mat_vec(m: &[[f32; 3]; 3], v: [f32; 3]) -> [f32; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// The raw value of one term for one env (spec §4 formulas). `scratch` is reused storage.
pub fn term_value(
    term: &RewardTerm,
    c: &RewardContext<'_>,
    scratch: &mut Vec<(f32, [f32; 3])>,
) -> f32 {
    let f = c.frame;
    let s_cmd = command_speed(c.command);
    match term {
        RewardTerm::MpcCom(p) => landmark_exp(c, PlanQuantity::Com, f.com_m, p.w, scratch),
        RewardTerm::MpcLinVel(p) => landmark_exp(c, PlanQuantity::Vel, f.com_vel_m_s, p.w, scratch),
        RewardTerm::MpcAngVel(p) => {
            let Some(plans) = c.plans else { return 0.0 };
            plans.landmark_targets(c.mode, c.landmarks, PlanQuantity::AngMom, c.t_secs, scratch);
            if scratch.is_empty() {
                return 0.0;
            }
            for t in scratch.iter_mut() {
                t.1 = mat_vec(&c.inertia_inv, t.1);
            }
            (-p.w * weighted_landmark_error(f.base_ang_vel_world_rad_s, scratch, [1.0; 3])).exp()
        }
        RewardTerm::MpcAngMom(p) => {
            let Some(plans) = c.plans else { return 0.0 };
            let k = f.ang_mom_kgm2_s;
            let dt = c.step_dt_secs.max(1e-6);
            let k_rate = [
                (k[0] - c.prev_ang_mom[0]) / dt,
                (k[1] - c.prev_ang_mom[1]) / dt,
                (k[2] - c.prev_ang_mom[2]) / dt,
            ];
            plans.landmark_targets(c.mode, c.landmarks, PlanQuantity::AngMom, c.t_secs, scratch);
            if scratch.is_empty() {
                return 0.0;
            }
            let e_k = weighted_landmark_error(k, scratch, p.q_k);
            plans.landmark_targets(
                c.mode,
                c.landmarks,
                PlanQuantity::AngMomRate,
                c.t_secs,
                scratch,
            );
            let e_kd = weighted_landmark_error(k_rate, scratch, p.q_k_rate);
            -(p.w_k * e_k + p.w_k_rate * e_kd)
        }
        RewardTerm::MpcFoot(p) => {
            let Some(latest) = c.plans.and_then(PlanHistory::latest) else {
                return 0.0;
            };
            if s_cmd <= 0.1 {
                return 1.0;
            }
            let swing = mpc_swing(c.phase_rad);
            let mut sum = 0.0;
            let mut count = 0;
            for foot in 0..2 {
                let (Some(true), Some(Some(target)), Some(fs)) = (
                    swing.get(foot).copied(),
                    latest.landing_targets_m.get(foot),
                    f.feet.get(foot),
                ) else {
                    continue;
                };
                let dx = fs.pos_m[0] - target[0];
                let dy = fs.pos_m[1] - target[1];
                sum += (-(dx * dx + dy * dy) / (p.sigma * p.sigma)).exp();
                count += 1;
            }
            if count == 0 { 1.0 } else { sum / count as f32 }
        }
        RewardTerm::MpcGrf(_) => {
            let Some(plans) = c.plans else { return 0.0 };
            let forces = match (c.mode, plans.latest()) {
                (_, None) => return 0.0,
                (LandmarkMode::Plan, Some(p)) => {
                    p.foot_forces_n.first().copied().unwrap_or([[0.0; 3]; 2])
                }
                (LandmarkMode::TimeAligned, Some(p)) => p.forces_at(c.t_secs),
            };
            let mut sq = 0.0;
            for (foot, planned) in f.feet.iter().zip(forces.iter()) {
                for (a, b) in foot.force_n.iter().zip(planned.iter()) {
                    sq += (a - b) * (a - b);
                }
            }
            -(sq / 6.0).sqrt()
        }
        RewardTerm::TrackLinVel(p) => {
            let v = f.base_lin_vel_base();
            let e = (c.command[0] - v[0]).powi(2) + (c.command[1] - v[1]).powi(2) + v[2] * v[2];
            (-e / p.std_sq).exp()
        }
        RewardTerm::TrackAngVel(p) => {
            let w = f.base_ang_vel_base();
            let e = (c.command[2] - w[2]).powi(2) + w[0] * w[0] + w[1] * w[1];
            (-e / p.std_sq).exp()
        }
        RewardTerm::Upright(p) => {
            let g = f.projected_gravity();
            (-(g[0] * g[0] + g[1] * g[1]) / p.std_sq).exp()
        }
        RewardTerm::Pose(p) => {
            let regime = if s_cmd < p.walking_threshold {
                0
            } else if s_cmd < p.running_threshold {
                1
            } else {
                2
            };
            let n = f.joint_pos_rad.len();
            if n == 0 {
                return 1.0;
            }
            let mut acc = 0.0;
            for (j, q) in f.joint_pos_rad.iter().enumerate() {
                let q0 = c.joints.default_pos_rad.get(j).copied().unwrap_or(0.0);
                let name = c
                    .joints
                    .names
                    .get(j)
                    .map(|n| n.to_ascii_lowercase())
                    .unwrap_or_default();
                let sig = p
                    .sigma_rad
                    .iter()
                    .find(|(pat, _)| name.contains(&pat.to_ascii_lowercase()))
                    .map(|(_, s)| *s)
                    .unwrap_or(p.default_sigma_rad);
                let s = sig.get(regime).copied().unwrap_or(1.0);
                acc += (q - q0) * (q - q0) / (s * s);
            }
            (-acc / n as f32).exp()
        }
        RewardTerm::DofPosLimits(p) => {
            let mut v = 0.0;
            for (j, q) in f.joint_pos_rad.iter().enumerate() {
                let Some(Some([lo, hi])) = c.joints.limits_rad.get(j) else {
                    continue;
                };
                let mid = 0.5 * (lo + hi);
                let half = 0.5 * (hi - lo) * p.soft_ratio;
                let (slo, shi) = (mid - half, mid + half);
                if *q < slo {
                    v += slo - q;
                } else if *q > shi {
                    v += q - shi;
                }
            }
            v
        }
        RewardTerm::ActionRateL2(_) => c
            .action
            .iter()
            .zip(c.prev_action)
            .map(|(a, b)| (a - b) * (a - b))
            .sum(),
        RewardTerm::FootClearance(p) => {
            if s_cmd <= p.command_threshold {
                return 0.0;
            }
            f.feet
                .iter()
                .map(|ft| {
                    let h = ft.pos_m[2] - c.ground_z_m;
                    (h - p.target_height_m).abs() * (ft.vel_m_s[0].hypot(ft.vel_m_s[1]))
                })
                .sum()
        }
        RewardTerm::FootSwingHeight(p) => {
            if s_cmd <= p.command_threshold {
                return 0.0;
            }
            c.feet
                .iter()
                .filter(|h| h.first_contact)
                .map(|h| (h.landed_peak_m / p.target_height_m - 1.0).powi(2))
                .sum()
        }
        RewardTerm::SoftLanding(_) => f
            .feet
            .iter()
            .zip(c.feet.iter())
            .filter(|(_, h)| h.first_contact)
            .map(|(ft, _)| norm_sq(ft.force_n).sqrt())
            .sum(),
        RewardTerm::FootGait(p) => {
            if s_cmd <= p.command_threshold {
                return 0.0;
            }
            let desired = desired_stance(c.phase_rad, p.offsets, p.stance_threshold);
            let hits = f
                .feet
                .iter()
                .zip(desired.iter())
                .filter(|(ft, d)| ft.in_contact == **d)
                .count();
            hits as f32 / 2.0
        }
        RewardTerm::GaitReference(p) => {
            let bumps = swing_bumps(c.phase_rad, p.offsets, s_cmd > p.command_threshold);
            let mut sq = 0.0;
            for (j, q) in f.joint_pos_rad.iter().enumerate() {
                let q0 = c.joints.default_pos_rad.get(j).copied().unwrap_or(0.0);
                let q_ref =
                    q0 + gait_reference_offset(p, c.joints.names.get(j).map(String::as_str), bumps);
                sq += (q - q_ref) * (q - q_ref);
            }
            (-sq.sqrt() / p.sigma_rad).exp()
        }
        RewardTerm::StandStill(p) => {
            if s_cmd >= p.command_threshold {
                return 0.0;
            }
            f.joint_pos_rad
                .iter()
                .enumerate()
                .map(|(j, q)| {
                    let q0 = c.joints.default_pos_rad.get(j).copied().unwrap_or(0.0);
                    (q - q0) * (q - q0)
                })
                .sum()
        }
        RewardTerm::FootFlatOrientation(p) => {
            let sum: f32 = f
                .feet
                .iter()
                .map(|ft| {
                    let q = ft.quat_xyzw;
                    (-2.0 * (q[0] * q[0] + q[1] * q[1]) / p.sigma).exp()
                })
                .sum();
            sum / 2.0
        }
        RewardTerm::FeetTooNear(p) => {
            let [l, r] = &f.feet;
            let d = (l.pos_m[0] - r.pos_m[0]).hypot(l.pos_m[1] - r.pos_m[1]);
            (p.min_distance_m - d).max(0.0)
        }
        RewardTerm::AngularMomentum(_) => norm_sq(f.ang_mom_kgm2_s),
        RewardTerm::BodyAngVel(_) => {
            let w = f.base_ang_vel_world_rad_s;
            w[0] * w[0] + w[1] * w[1]
        }
        RewardTerm::FootSlip(p) => {
            if s_cmd <= p.command_threshold {
                return 0.0;
            }
            f.feet
                .iter()
                .filter(|ft| ft.in_contact)
                .map(|ft| ft.vel_m_s[0] * ft.vel_m_s[0] + ft.vel_m_s[1] * ft.vel_m_s[1])
                .sum()
        }
        RewardTerm::Alive(_) => 1.0,
    }
}

/// The swing offset of one joint: the first pattern of `swing_offsets_rad` contained in its
/// name, times the bump of the side its suffix names (0 for a joint of neither side).
pub fn gait_reference_offset(p: &GaitReferenceParams, name: Option<&str>, bumps: [f32; 2]) -> f32 {
    let Some((side, offset)) = swing_pattern(&p.swing_offsets_rad, &p.side_suffixes, name) else {
        return 0.0;
    };
    offset * bumps.get(side).copied().unwrap_or(0.0)
}

/// The (left, right) swing bumps max(0, sin(φ + 2π·o_side)) of the gait clock, zero for both
/// sides while not moving.
pub fn swing_bumps(phase_rad: f32, offsets: [f32; 2], moving: bool) -> [f32; 2] {
    let two_pi = 2.0 * std::f32::consts::PI;
    offsets.map(|o| {
        if moving {
            (phase_rad + two_pi * o).sin().max(0.0)
        } else {
            0.0
        }
    })
}

/// The (side, mid-swing offset) of a joint by name: the side whose suffix the name ends with
/// (case-insensitive) and the first pattern of `offsets_rad` the name contains (0 if none);
/// `None` for a joint of neither side.
pub fn swing_pattern(
    offsets_rad: &TermMap<f32>,
    side_suffixes: &[String; 2],
    name: Option<&str>,
) -> Option<(usize, f32)> {
    let lower = name?.to_ascii_lowercase();
    let side = side_suffixes
        .iter()
        .position(|s| lower.ends_with(&s.to_ascii_lowercase()))?;
    let offset = offsets_rad
        .iter()
        .find(|(pat, _)| lower.contains(&pat.to_ascii_lowercase()))
        .map(|(_, v)| *v)
        .unwrap_or(0.0);
    Some((side, offset))
}

fn landmark_exp(
    c: &RewardContext<'_>,
    q: PlanQuantity,
    x: [f32; 3],
    w: f32,
    scratch: &mut Vec<(f32, [f32; 3])>,
) -> f32 {
    let Some(plans) = c.plans else { return 0.0 };
    plans.landmark_targets(c.mode, c.landmarks, q, c.t_secs, scratch);
    if scratch.is_empty() {
        return 0.0;
    }
    (-w * weighted_landmark_error(x, scratch, [1.0; 3])).exp()
}

/// Term names, weights and raw per-env values: what the app shows and edits.
#[derive(Debug, Clone, PartialEq)]
pub struct TermTable {
    /// Term names in config order.
    pub names: Vec<String>,
    /// Term kinds (`mpc_com`, `pose`, …).
    pub kinds: Vec<String>,
    /// Current weights.
    pub weights: Vec<f32>,
    /// Raw values of the last step, `[num_envs × terms]`.
    pub raw: Vec<f32>,
}

impl TermTable {
    /// Number of terms.
    pub fn num_terms(&self) -> usize {
        self.names.len()
    }
    /// Raw value of term `term` in env `env`.
    pub fn raw_value(&self, env: usize, term: usize) -> Option<f32> {
        self.raw.get(env * self.names.len() + term).copied()
    }
}

/// Computes step rewards from the configured terms.
#[derive(Debug, Clone)]
pub struct RewardManager {
    terms: Vec<RewardTerm>,
    table: TermTable,
    /// `[num_envs × terms]` running episode sums of value × weight × dt.
    episode_sums: Vec<f64>,
    /// Per term: sum over finished episodes of (episode sum / episode length in s), and count.
    finished: Vec<f64>,
    finished_count: u64,
    scratch: Vec<(f32, [f32; 3])>,
    num_envs: usize,
}

impl RewardManager {
    /// A manager for `num_envs` envs with the terms of `rewards` (in order).
    pub fn new(rewards: &TermMap<RewardEntry>, num_envs: usize) -> Self {
        let names: Vec<String> = rewards.names().map(str::to_string).collect();
        let kinds = rewards
            .iter()
            .map(|(_, e)| e.term.kind().to_string())
            .collect();
        let weights = rewards.iter().map(|(_, e)| e.weight).collect();
        let terms = rewards.iter().map(|(_, e)| e.term.clone()).collect();
        let n = names.len();
        Self {
            terms,
            table: TermTable {
                names,
                kinds,
                weights,
                raw: vec![0.0; num_envs * n],
            },
            episode_sums: vec![0.0; num_envs * n],
            finished: vec![0.0; n],
            finished_count: 0,
            scratch: Vec::new(),
            num_envs,
        }
    }

    /// The term table (names, weights, raw values of the last step).
    pub fn table(&self) -> &TermTable {
        &self.table
    }

    /// Sets the weight of a term by name (applies from the next step). Returns false for an
    /// unknown name or a non-finite weight.
    pub fn set_weight(&mut self, name: &str, weight: f32) -> bool {
        if !weight.is_finite() {
            return false;
        }
        let Some(i) = self.table.names.iter().position(|n| n == name) else {
            return false;
        };
        match self.table.weights.get_mut(i) {
            Some(w) => {
                *w = weight;
                true
            }
            None => false,
        }
    }

    /// Computes env `env`'s raw term values, stores them, and returns the step reward
    /// Σ value × weight × dt.
    pub fn compute_env(&mut self, env: usize, ctx: &RewardContext<'_>) -> f32 {
        let n = self.terms.len();
        let dt = ctx.step_dt_secs;
        let mut total = 0.0f32;
        for (i, term) in self.terms.iter().enumerate() {
            let v = term_value(term, ctx, &mut self.scratch);
            let v = if v.is_finite() { v } else { 0.0 };
            if let Some(slot) = self.table.raw.get_mut(env * n + i) {
                *slot = v;
            }
            let w = self.table.weights.get(i).copied().unwrap_or(0.0);
            let r = v * w * dt;
            total += r;
            if let Some(s) = self.episode_sums.get_mut(env * n + i) {
                *s += r as f64;
            }
        }
        total
    }

    /// Closes env `env`'s episode of `episode_secs` for logging and zeroes its sums.
    pub fn end_episode(&mut self, env: usize, episode_secs: f32) {
        let n = self.terms.len();
        let len = episode_secs.max(1e-6) as f64;
        for i in 0..n {
            if let (Some(s), Some(acc)) = (
                self.episode_sums.get_mut(env * n + i),
                self.finished.get_mut(i),
            ) {
                *acc += *s / len;
                *s = 0.0;
            }
        }
        self.finished_count += 1;
    }

    /// `Episode_Reward/<term>` means over the episodes finished since the last call; drains.
    pub fn drain_log(&mut self, out: &mut Vec<(String, f64)>) {
        if self.finished_count == 0 {
            return;
        }
        let c = self.finished_count as f64;
        for (name, acc) in self.table.names.iter().zip(self.finished.iter_mut()) {
            out.push((format!("Episode_Reward/{name}"), *acc / c));
            *acc = 0.0;
        }
        self.finished_count = 0;
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }
}

/// Base linear velocity of `frame` in its yaw frame (for tracking metrics).
pub fn base_lin_vel_body(frame: &RobotFrame) -> [f32; 3] {
    quat_rotate_inv(frame.base_quat_xyzw, frame.base_lin_vel_world_m_s)
}
