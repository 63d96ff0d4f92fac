//! Stored MPC plans, the per-env plan history and the landmark sampling of both modes
//! (spec §4.1 "plan mode", §8.1 "time-aligned mode").
//!
//! A [`PlanRecord`] is this crate's copy of one solve for one env: predicted states
//! x̂₁…x̂_N (stage j ↔ x̂_{j+1}, which lies `(j+1)·dt` after the solve), the per-stage foot
//! forces, and the landing targets. [`PlanHistory`] keeps the last P of them.
use std::collections::VecDeque;

use super::config::LandmarkMode;
use super::math::lerp;

/// One env's plan from one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanRecord {
    /// Env time of the solve [s] (time since the episode started).
    pub solved_at_secs: f64,
    /// MPC step [s].
    pub dt_secs: f32,
    /// Predicted CoM, world frame, stages 1…N: `[N]`.
    pub com_m: Vec<[f32; 3]>,
    /// Predicted CoM velocity l̂/m, world: `[N]`.
    pub vel_m_s: Vec<[f32; 3]>,
    /// Predicted centroidal angular momentum k̂, world: `[N]`.
    pub ang_mom: Vec<[f32; 3]>,
    /// k̂̇ by forward differences over dt, last value repeated: `[N]`.
    pub ang_mom_rate: Vec<[f32; 3]>,
    /// Planned foot forces (left, right) per stage 0…N−1, world [N].
    pub foot_forces_n: Vec<[[f32; 3]; 2]>,
    /// Per foot: the first touchdown position in the plan.
    pub landing_targets_m: [Option<[f32; 3]>; 2],
}

/// Which predicted quantity to sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanQuantity {
    /// ĉ.
    Com,
    /// l̂/m.
    Vel,
    /// k̂.
    AngMom,
    /// k̂̇.
    AngMomRate,
}

impl PlanRecord {
    /// Forward differences of `ang_mom` over dt (last value repeated), as spec §1.10.
    pub fn rates_from(ang_mom: &[[f32; 3]], dt_secs: f32) -> Vec<[f32; 3]> {
        let n = ang_mom.len();
        let mut out = Vec::with_capacity(n);
        for j in 0..n {
            let r = match (ang_mom.get(j), ang_mom.get(j + 1)) {
                (Some(a), Some(b)) => [
                    (b[0] - a[0]) / dt_secs,
                    (b[1] - a[1]) / dt_secs,
                    (b[2] - a[2]) / dt_secs,
                ],
                _ => out.last().copied().unwrap_or([0.0; 3]),
            };
            out.push(r);
        }
        out
    }

    /// Horizon length N.
    pub fn horizon(&self) -> usize {
        self.com_m.len()
    }

    fn series(&self, q: PlanQuantity) -> &[[f32; 3]] {
        match q {
            PlanQuantity::Com => &self.com_m,
            PlanQuantity::Vel => &self.vel_m_s,
            PlanQuantity::AngMom => &self.ang_mom,
            PlanQuantity::AngMomRate => &self.ang_mom_rate,
        }
    }

    /// Linear interpolation at fractional stage index `s` (0 ↔ x̂₁), with the lower knot
    /// clamped to [0, N−2] and the fraction to [0, 1] (so s ≤ 0 gives x̂₁, s ≥ N−1 gives x̂_N).
    pub fn sample(&self, q: PlanQuantity, s: f32) -> [f32; 3] {
        let xs = self.series(q);
        let n = xs.len();
        if n == 0 {
            return [0.0; 3];
        }
        if n == 1 {
            return xs.first().copied().unwrap_or([0.0; 3]);
        }
        let s = if s.is_finite() { s } else { 0.0 };
        let lo = (s.floor().max(0.0) as usize).min(n - 2);
        let frac = (s - lo as f32).clamp(0.0, 1.0);
        match (xs.get(lo), xs.get(lo + 1)) {
            (Some(a), Some(b)) => lerp(*a, *b, frac),
            _ => [0.0; 3],
        }
    }

    /// Fractional stage index at env time `t_secs`: stage j sits at `solved_at + (j+1)·dt`.
    pub fn stage_at(&self, t_secs: f64) -> f32 {
        ((t_secs - self.solved_at_secs) / self.dt_secs as f64 - 1.0) as f32
    }

    /// The foot forces of the stage that covers env time `t_secs` (stage 0 before the solve).
    pub fn forces_at(&self, t_secs: f64) -> [[f32; 3]; 2] {
        let k = ((t_secs - self.solved_at_secs) / self.dt_secs as f64).floor();
        let k = if k.is_finite() && k > 0.0 {
            k as usize
        } else {
            0
        };
        let last = self.foot_forces_n.len().saturating_sub(1);
        self.foot_forces_n
            .get(k.min(last))
            .copied()
            .unwrap_or([[0.0; 3]; 2])
    }
}

/// Landmark fractions and tapered weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmarks {
    /// f_ℓ ∈ [0, 1].
    pub fractions: Vec<f32>,
    /// α_ℓ.
    pub alphas: Vec<f32>,
}

impl Landmarks {
    /// Stage positions s_ℓ = f_ℓ (N − 1) in a plan of horizon `n`.
    pub fn stage_positions(&self, n: usize) -> Vec<f32> {
        let top = n.saturating_sub(1) as f32;
        self.fractions.iter().map(|f| f * top).collect()
    }
    /// Lead times τ_ℓ = (s_ℓ + 1)·dt after the solve [s].
    pub fn lead_times_secs(&self, n: usize, dt_secs: f32) -> Vec<f32> {
        self.stage_positions(n)
            .iter()
            .map(|s| (s + 1.0) * dt_secs)
            .collect()
    }
}

/// The last P plans of one env, newest last.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlanHistory {
    capacity: usize,
    plans: VecDeque<PlanRecord>,
}

impl PlanHistory {
    /// An empty history of at most `capacity` plans (at least 1).
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity: capacity.max(1),
            plans: VecDeque::new(),
        }
    }
    /// Appends a plan, dropping the oldest when full.
    pub fn push(&mut self, plan: PlanRecord) {
        while self.plans.len() >= self.capacity {
            self.plans.pop_front();
        }
        self.plans.push_back(plan);
    }
    /// Forgets every plan (env reset).
    pub fn clear(&mut self) {
        self.plans.clear();
    }
    /// The newest plan.
    pub fn latest(&self) -> Option<&PlanRecord> {
        self.plans.back()
    }
    /// Plans, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &PlanRecord> {
        self.plans.iter()
    }
    /// Number of stored plans.
    pub fn len(&self) -> usize {
        self.plans.len()
    }
    /// True when no plan is stored.
    pub fn is_empty(&self) -> bool {
        self.plans.is_empty()
    }

    /// Time-aligned mode: the newest plan solved at or before `t_secs − lead_secs`, or the
    /// oldest stored plan when none is that old (the history is still filling after a reset).
    pub fn plan_for_lead(&self, t_secs: f64, lead_secs: f32) -> Option<&PlanRecord> {
        let cutoff = t_secs - lead_secs as f64 + 1e-6;
        self.plans
            .iter()
            .rev()
            .find(|p| p.solved_at_secs <= cutoff)
            .or_else(|| self.plans.front())
    }

    /// The landmark targets of quantity `q` at env time `t_secs`, one `(α_ℓ, x̂_ℓ)` per
    /// landmark; empty when no plan is stored.
    ///
    /// - `Plan`: the latest plan sampled at s_ℓ = f_ℓ (N−1).
    /// - `TimeAligned`: for landmark ℓ with lead τ_ℓ, the plan solved closest before t − τ_ℓ,
    ///   evaluated at time t (what that plan predicted for now).
    pub fn landmark_targets(
        &self,
        mode: LandmarkMode,
        landmarks: &Landmarks,
        q: PlanQuantity,
        t_secs: f64,
        out: &mut Vec<(f32, [f32; 3])>,
    ) {
        out.clear();
        let Some(latest) = self.latest() else { return };
        let n = latest.horizon();
        match mode {
            LandmarkMode::Plan => {
                for (s, a) in landmarks.stage_positions(n).iter().zip(&landmarks.alphas) {
                    out.push((*a, latest.sample(q, *s)));
                }
            }
            LandmarkMode::TimeAligned => {
                let leads = landmarks.lead_times_secs(n, latest.dt_secs);
                for (lead, a) in leads.iter().zip(&landmarks.alphas) {
                    if let Some(p) = self.plan_for_lead(t_secs, *lead) {
                        out.push((*a, p.sample(q, p.stage_at(t_secs))));
                    }
                }
            }
        }
    }
}

/// Σ_ℓ α_ℓ · ‖x − x̂_ℓ‖² (optionally per-axis weighted).
pub fn weighted_landmark_error(x: [f32; 3], targets: &[(f32, [f32; 3])], axis_w: [f32; 3]) -> f32 {
    targets
        .iter()
        .map(|(a, t)| {
            let e = [x[0] - t[0], x[1] - t[1], x[2] - t[2]];
            a * (axis_w[0] * e[0] * e[0] + axis_w[1] * e[1] * e[1] + axis_w[2] * e[2] * e[2])
        })
        .sum()
}
