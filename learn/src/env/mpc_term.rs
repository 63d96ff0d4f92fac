//! The MPC command term (spec §1.11): every `run_every_n_steps` policy steps (global counter,
//! all envs on the same step) it builds a [`CentroidalInput`] per env from the exact
//! centroidal state and the gait phase, calls the batched, warm-started planner, and stores
//! each env's plan in its [`PlanHistory`]. Solver failures are counted per env and logged;
//! they never stop training (a failed env keeps its previous plans).
use std::time::Instant;

use mpcrl_mpc::{CentroidalInput, CentroidalPlan, CentroidalPlanner, SolveStatus};

use super::config::MpcTermConfig;
use super::error::EnvError;
use super::plan::{Landmarks, PlanHistory, PlanQuantity, PlanRecord};

/// Solver bookkeeping for logs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MpcStats {
    /// Batched solves since the last drain.
    pub solves: u64,
    /// Env plans that failed (non-finite or infeasible) since the last drain.
    pub failures: u64,
    /// Env plans that hit the iteration cap (kept; non-convergence is a status).
    pub max_iterations: u64,
    /// Env plans since the last drain.
    pub env_plans: u64,
    /// Wall time in the planner since the last drain [s].
    pub solve_secs: f64,
    /// Sum of ADMM iterations since the last drain.
    pub iterations: u64,
}

/// The MPC command term.
#[derive(Debug)]
pub struct MpcCommandTerm {
    cfg: MpcTermConfig,
    planner: CentroidalPlanner,
    histories: Vec<PlanHistory>,
    landmarks: Landmarks,
    inertia_inv: [[f32; 3]; 3],
    steps: u64,
    failures_per_env: Vec<u64>,
    stats: MpcStats,
    /// Wall seconds of the last batched solve (all envs).
    last_solve_secs: f64,
}

/// Inverse of a 3×3 matrix (identity when singular).
pub fn inverse3(m: [[f64; 3]; 3]) -> [[f32; 3]; 3] {
    let [[a, b, c], [d, e, f], [g, h, i]] = m;
    let det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    if !det.is_finite() || det.abs() < 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let inv = [
        [
            (e * i - f * h) / det,
            (c * h - b * i) / det,
            (b * f - c * e) / det,
        ],
        [
            (f * g - d * i) / det,
            (a * i - c * g) / det,
            (c * d - a * f) / det,
        ],
        [
            (d * h - e * g) / det,
            (b * g - a * h) / det,
            (a * e - b * d) / det,
        ],
    ];
    inv.map(|r| r.map(|v| v as f32))
}

impl MpcCommandTerm {
    /// A term for `num_envs` envs at policy step `step_dt_secs`.
    pub fn new(cfg: &MpcTermConfig, num_envs: usize, step_dt_secs: f32) -> Result<Self, EnvError> {
        let planner = CentroidalPlanner::new(cfg.params.clone(), num_envs)
            .map_err(|e| EnvError::Mpc(e.to_string()))?;
        let p = cfg.plan_history_len(step_dt_secs);
        Ok(Self {
            inertia_inv: inverse3(cfg.params.inertia_kgm2),
            landmarks: Landmarks {
                fractions: cfg.landmark_fractions.clone(),
                alphas: cfg.landmark_alphas.clone(),
            },
            histories: vec![PlanHistory::new(p); num_envs],
            planner,
            steps: 0,
            failures_per_env: vec![0; num_envs],
            stats: MpcStats::default(),
            last_solve_secs: 0.0,
            cfg: cfg.clone(),
        })
    }

    /// The term's configuration.
    pub fn config(&self) -> &MpcTermConfig {
        &self.cfg
    }
    /// Landmark fractions and weights.
    pub fn landmarks(&self) -> &Landmarks {
        &self.landmarks
    }
    /// Ī⁻¹ of the model.
    pub fn inertia_inv(&self) -> [[f32; 3]; 3] {
        self.inertia_inv
    }
    /// Env `env`'s plan history.
    pub fn history(&self, env: usize) -> Option<&PlanHistory> {
        self.histories.get(env)
    }
    /// All histories.
    pub fn histories(&self) -> &[PlanHistory] {
        &self.histories
    }
    /// Wall seconds of the last batched solve of all envs (0 before the first).
    pub fn last_solve_secs(&self) -> f64 {
        self.last_solve_secs
    }
    /// The planner's raw plans of the last solve (for viewers and recordings).
    pub fn last_plans(&self) -> &[CentroidalPlan] {
        self.planner.plans()
    }
    /// Failed plans per env since construction.
    pub fn failures_per_env(&self) -> &[u64] {
        &self.failures_per_env
    }
    /// Stats since the last drain; resets them.
    pub fn drain_stats(&mut self) -> MpcStats {
        std::mem::take(&mut self.stats)
    }

    /// Live parameter edit (the planner keeps warm starts unless the horizon changes).
    pub fn set_params(&mut self, params: mpcrl_mpc::CentroidalParams) -> Result<(), EnvError> {
        self.planner
            .set_params(params.clone())
            .map_err(|e| EnvError::Mpc(e.to_string()))?;
        self.inertia_inv = inverse3(params.inertia_kgm2);
        self.cfg.params = params;
        Ok(())
    }

    /// Episode reset of env `env`: forget its plans, zero u_prev and its warm start.
    pub fn reset_env(&mut self, env: usize) {
        if let Some(h) = self.histories.get_mut(env) {
            h.clear();
        }
        if let Err(e) = self.planner.reset_env(env) {
            tracing::warn!("mpc: reset of env {env}: {e}");
        }
    }

    /// Whether this policy step solves (call once per step, after resets).
    pub fn tick(&mut self) -> bool {
        let solve = self.steps % self.cfg.run_every_n_steps.max(1) as u64 == 0;
        self.steps += 1;
        solve
    }

    /// Solves all envs and stores the plans; `env_time_secs[i]` is env i's episode time.
    pub fn solve(&mut self, inputs: &[CentroidalInput], env_time_secs: &[f64]) {
        let t0 = Instant::now();
        let plans = match self.planner.plan(inputs) {
            Ok(p) => p,
            Err(e) => {
                tracing::warn!("mpc: planner call failed: {e}");
                self.stats.failures += inputs.len() as u64;
                return;
            }
        };
        self.stats.solves += 1;
        let mass = self.cfg.params.mass_kg as f32;
        for (env, plan) in plans.iter().enumerate() {
            self.stats.env_plans += 1;
            self.stats.iterations += plan.iterations as u64;
            let finite = plan.states.iter().all(|s| s.iter().all(|v| v.is_finite()))
                && plan
                    .foot_wrenches
                    .iter()
                    .all(|w| w.iter().all(|f| f.iter().all(|v| v.is_finite())));
            let failed = !finite
                || matches!(
                    plan.status,
                    SolveStatus::NumericalError | SolveStatus::Infeasible
                );
            if failed || plan.states.is_empty() {
                self.stats.failures += 1;
                if let Some(f) = self.failures_per_env.get_mut(env) {
                    *f += 1;
                }
                continue;
            }
            if plan.status == SolveStatus::MaxIterations {
                self.stats.max_iterations += 1;
            }
            let t = env_time_secs.get(env).copied().unwrap_or(0.0);
            let rec = record_from_plan(plan, mass, t);
            if let Some(h) = self.histories.get_mut(env) {
                h.push(rec);
            }
        }
        self.last_solve_secs = t0.elapsed().as_secs_f64();
        self.stats.solve_secs += self.last_solve_secs;
    }

    /// The sliding critic targets (spec §3.5) of env `env` at env time `t_secs`:
    /// ĉ(τ), k̂(τ) at fractional index τ/dt of the latest plan.
    pub fn sliding_targets(&self, env: usize, t_secs: f64) -> Option<([f32; 3], [f32; 3])> {
        let p = self.histories.get(env)?.latest()?;
        let s = ((t_secs - p.solved_at_secs) / p.dt_secs as f64) as f32;
        Some((
            p.sample(PlanQuantity::Com, s),
            p.sample(PlanQuantity::AngMom, s),
        ))
    }
}

/// Converts a planner result into this crate's [`PlanRecord`].
pub fn record_from_plan(plan: &CentroidalPlan, mass_kg: f32, solved_at_secs: f64) -> PlanRecord {
    let m = if mass_kg > 0.0 { mass_kg } else { 1.0 };
    let com: Vec<[f32; 3]> = plan.states.iter().map(|s| [s[0], s[1], s[2]]).collect();
    let vel: Vec<[f32; 3]> = plan
        .states
        .iter()
        .map(|s| [s[3] / m, s[4] / m, s[5] / m])
        .collect();
    let k: Vec<[f32; 3]> = plan.states.iter().map(|s| [s[6], s[7], s[8]]).collect();
    let dt = if plan.dt_secs > 0.0 {
        plan.dt_secs
    } else {
        0.07
    };
    PlanRecord {
        solved_at_secs,
        dt_secs: dt,
        ang_mom_rate: PlanRecord::rates_from(&k, dt),
        com_m: com,
        vel_m_s: vel,
        ang_mom: k,
        foot_forces_n: plan
            .foot_wrenches
            .iter()
            .map(|w| [[w[0][0], w[0][1], w[0][2]], [w[1][0], w[1][1], w[1][2]]])
            .collect(),
        landing_targets_m: [
            plan.contact.landing_targets[0].map(|t| t.pos_world_m),
            plan.contact.landing_targets[1].map(|t| t.pos_world_m),
        ],
    }
}
