//! π^n MPC: the batched, horizon-parallel, construction-free ADMM (spec `seed0-mpcrl.md` §2).
//!
//! Data layout: envs are grouped in blocks of [`LANES`]; every quantity of a block is stored as
//! `[T; LANES]` (struct of arrays, env innermost), so each scalar operation of the algorithm
//! becomes one vector operation across the block's envs. A block is solved start to finish by
//! one rayon worker (its working set stays in that core's cache across iterations); blocks are
//! independent, and every env's arithmetic depends only on its own data, so results are
//! bit-identical for any thread count and any batch composition.
//!
//! Per (env, stage) the solver keeps Ā_k = [[A_k, B_k], [0, I]] implicitly as A_k and B_k (and
//! their transposes, packed to their nonzeros); every product with Ā_k, Ā_kᵀ, B̄_k, B̄_kᵀ is done
//! through them. Both per-stage linear solves are rank-nx updates of a diagonal and come in two
//! forms ([`StepForm`]): the x̄ step applies H_k = (Q̄ + ρI + ρĀ_kᵀĀ_k)⁻¹ by default in low-rank
//! form, through A_k, B_k, a diagonal and the dense nx × nx inverse of
//! S_k = ρ⁻¹I + G_kD_k⁻¹G_kᵀ, or as the dense inverse; the Δu step multiplies by default by the
//! dense ρ(W_Δu + ρB̄_kᵀB̄_k)⁻¹, or applies it in low-rank form through B_k, a diagonal and the
//! dense nx × nx inverse of ρS_k = I + ρB_kD_u⁻¹B_kᵀ.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::MpcError;
use crate::float::Real;
use crate::problem::{ConeKind, MpcProblem, validate_slice};
use crate::solution::{EnvSolution, SolveStatus};

/// Envs per SoA block: 16, so each lane operation is two independent 256-bit vector operations
/// in f32 (four in f64); 16 took ≈ 25 % less CPU than 8 and 32 (`mpc/README.md`, design
/// decision 18).
pub const LANES: usize = 16;

/// Coordinate-descent sweeps of the shifted warm start's last-stage input fit
/// (`PiMpcSolver`'s `fit_last_input`; 3, 10 and 30 sweeps gave the same warm iterations within
/// 1 %, `mpc/README.md` design decision 20).
const LAST_FIT_SWEEPS: usize = 10;

type Lane<T> = [T; LANES];

/// Settings of the π^n MPC solver. Defaults are the MPC-RL settings (spec §2.9) plus a
/// residual stop.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PiMpcSettings {
    /// ADMM penalty ρ (default 1.0).
    pub rho: f64,
    /// Iteration cap (default 200).
    pub max_iter: u32,
    /// Stop an env when its residual (RMS of the iterate change, scaled units) is ≤ `eps`
    /// (default 1e-3). `0` runs every env to `max_iter` (the JAX reference behaviour).
    pub eps: f64,
    /// Nesterov acceleration with adaptive restart (default true).
    pub accelerate: bool,
    /// Restart factor η (default 0.999).
    pub restart_eta: f64,
    /// Diagonal cost preconditioning (default true).
    pub precondition: bool,
    /// Use the portable kernels even where AVX2+FMA is available (default false). The two
    /// kernels round differently (fused vs separate multiply-add), so results differ in the
    /// last bits between them; each is deterministic.
    pub portable_kernels: bool,
    /// Factor on the cost-based input scaling D_u = diag(1/√R) (default 1.0 = spec §2.8).
    /// The centroidal planner uses 0.05 with ρ = 3 (see `mpc/README.md`, design decision 7).
    pub input_scale: f64,
    /// Report the state trajectory as the dynamics' response to the returned inputs,
    /// x_{k+1} = A_k x_k + B_k u_k + e_k from x_0 in f64 (default true), instead of the ADMM
    /// copy z, which satisfies the dynamics only at convergence. The rollout is consistent with
    /// the inputs and, at N = 10, more accurate (median CoM error vs Clarabel at 200 iterations
    /// 4.7 → 1.0 mm; at N = 50 it is worse, see `mpc/README.md`); it can violate state boxes by
    /// the remaining ADMM error, the copy z cannot.
    pub rollout_states: bool,
    /// Re-pack still-running envs into full blocks once most of a block has stopped (default
    /// true; see `compact_below`), so a residual-stopped batch costs about its median env,
    /// not its slowest one.
    /// Results do not change (each env's arithmetic is independent of its block).
    pub compact: bool,
    /// With `compact`, a block hands on its running envs once at most this many of its
    /// [`LANES`] envs still run (default 6; 1…15; `mpc/README.md` design decisions 17, 18).
    pub compact_below: usize,
    /// Skip the entries of A, B, their transposes and the per-stage inverses that are zero in
    /// every env of a block and every stage (default true; the centroidal B_k is 72 % zeros,
    /// A 85 %). Results do not change beyond the sign of exact zeros.
    pub sparse_kernels: bool,
    /// Residual-balancing ρ per env (default false): every `rho_adapt_interval` iterations of
    /// an env, ρ ← ρ·√(r_prim / r_dual) (primal residual = change of the scaled duals, dual
    /// residual = ρ × change of the copies z, v) if that changes ρ by more than
    /// `rho_adapt_tolerance`×, clamped to [ρ/10⁴, 10⁴ρ] of `rho`; the env's scaled duals are
    /// rescaled, its acceleration restarts, and its block refactors. Each env's ρ depends only
    /// on its own iterates (results stay bit-identical for any batch composition and thread
    /// count), and a warm-started env starts from its last ρ.
    pub adaptive_rho: bool,
    /// Iterations between ρ checks of an env (default 25; ≥ 1).
    pub rho_adapt_interval: u32,
    /// Minimum factor of a ρ change (default 5; > 1).
    pub rho_adapt_tolerance: f64,
    /// Over-relaxation α of the copy and dynamics constraints (default 1.0 = none; 0 < α < 2):
    /// the z, v step and the duals use α·(x̄, B̄Δu, Āx̄ + ē) + (1 − α)·(ẑ, v̂, ẑ − v̂).
    pub relaxation: f64,
    /// How the x̄ step applies H_k = (Q̄_k + ρI + ρĀ_kᵀĀ_k)⁻¹ (default `low_rank`).
    pub state_step: StepForm,
    /// How the Δu step applies ρM_k⁻¹ = ρ(W_Δu + ρI + ρB_kᵀB_k)⁻¹ (default `dense`). The
    /// low-rank form pays where nu is large against nx: with the 18-input hands model it took
    /// 8–22 % less CPU at N = 30–50 and about the same at N = 10; with 12 inputs it is even
    /// (`mpc/README.md`, design decision 16).
    pub input_step: StepForm,
    /// Active-set polish of warm-started solves, in rounds per env (default 0 = off;
    /// `mpc/README.md`, design decisions 21 and 22). With `WarmStart::Shifted` or `Unshifted` and a
    /// previous plan, an env's previous inputs (shifted like the warm start) give a guess of
    /// which inputs sit at their bounds; [`crate::polish::polish_batch`] solves the problem with
    /// those inputs fixed exactly (a Riccati recursion in f64, later rounds as low-rank
    /// updates from its factors) and updates the guess from the KKT conditions, at most this
    /// many times. An env whose KKT conditions then hold is
    /// returned as solved with 0 ADMM iterations and the exact QP solution (to rounding); the
    /// others run ADMM as usual. Box constraints only: batches with friction cones are not
    /// polished. A polished env has no ADMM iterate for the next warm start: if a later solve
    /// of it falls back to ADMM, that solve starts cold.
    pub polish_rounds: u32,
    /// Active-set polish after ADMM, in rounds per env (default 0 = off; `mpc/README.md`,
    /// design decision 24), for any warm start, cold included. Every env that ADMM solved in
    /// the call (not a numerical error) is polished from the active set of its ADMM inputs
    /// (inputs within 1e-5·max(1, |bound|) of a bound count as fixed there, the guess the KKT
    /// check corrects); where its KKT conditions hold within this many rounds, its solution is
    /// replaced by the exact QP solution (to rounding) and reported as solved, with its ADMM
    /// iterations, residual 0 and the polish rounds. Otherwise the ADMM solution stays. The
    /// ADMM iterate stays the next warm start either way. Box constraints only, like
    /// `polish_rounds`.
    pub final_polish_rounds: u32,
}

/// Relative distance to a bound within which a previous plan's input counts as fixed there in
/// the polish's first guess (`max(1, |bound|)` units; the guess is corrected by the KKT check).
const POLISH_GUESS_TOL: f64 = 1e-5;

/// KKT tolerances of the solver's polish: a free input may leave its box by 1e-6 input units,
/// a fixed input's cost gradient may point into its box by 1e-6 cost units per input unit.
const POLISH_TOL: crate::polish::PolishTolerances = crate::polish::PolishTolerances {
    primal: 1e-6,
    dual: 1e-6,
};

/// How a step of an iteration applies its per-stage inverse: the x̄ step's
/// H_k = (Q̄_k + ρI + ρĀ_kᵀĀ_k)⁻¹ ([`PiMpcSettings::state_step`]) or the Δu step's
/// M_k⁻¹ = (W_Δu + ρB̄_kᵀB̄_k)⁻¹ ([`PiMpcSettings::input_step`]).
///
/// Both are rank-nx updates of a diagonal. With Ā_k = [[A_k, B_k], [0, I]],
/// Ā_kᵀĀ_k = G_kᵀG_k + diag(0, I) for G_k = [A_k B_k] (nx × nb), so H_k⁻¹ = D_k + ρG_kᵀG_k with
/// D_k = Q̄_k + ρI + ρ·diag(0, I); with B̄_k = [B_k; I], M_k = D_u + ρB_kᵀB_k with
/// D_u = W_Δu + ρI. The two forms solve the same iteration and differ in rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepForm {
    /// Multiply by the dense inverse (nb² multiply-adds per stage for H_k, nu² for M_k).
    Dense,
    /// Woodbury: (D + ρGᵀG)⁻¹ = D⁻¹ − D⁻¹Gᵀ S⁻¹ G D⁻¹ with the nx × nx S = ρ⁻¹I + G D⁻¹Gᵀ,
    /// applied through the (sparse) A_k, B_k and a dense S⁻¹, with an nx × nx factor per stage.
    /// The x̄ step: nx² + 2·nnz(G_k) + 2·nb operations per stage instead of nb² (centroidal
    /// model: 81 + 84 + 42 against 441; `mpc/README.md`, design decision 15); the Δu step:
    /// nx² + 2·nnz(B_k) + 2·nu instead of nu² (81 + 60 + 24 against 144; design decision 16).
    LowRank,
}

impl Default for PiMpcSettings {
    fn default() -> Self {
        Self {
            rho: 1.0,
            max_iter: 200,
            eps: 1e-3,
            accelerate: true,
            restart_eta: 0.999,
            precondition: true,
            portable_kernels: false,
            input_scale: 1.0,
            rollout_states: true,
            compact: true,
            compact_below: 6,
            sparse_kernels: true,
            adaptive_rho: false,
            rho_adapt_interval: 25,
            rho_adapt_tolerance: 5.0,
            relaxation: 1.0,
            state_step: StepForm::LowRank,
            input_step: StepForm::Dense,
            polish_rounds: 0,
            final_polish_rounds: 0,
        }
    }
}

impl PiMpcSettings {
    /// Checks ranges; errors name the field.
    pub fn validate(&self) -> Result<(), MpcError> {
        if !(self.rho.is_finite() && self.rho > 0.0) {
            return Err(MpcError::Config {
                field: "rho",
                reason: format!("expected finite > 0, got {}", self.rho),
            });
        }
        if !(self.input_scale.is_finite() && self.input_scale > 0.0) {
            return Err(MpcError::Config {
                field: "input_scale",
                reason: format!("expected finite > 0, got {}", self.input_scale),
            });
        }
        if !(1..LANES).contains(&self.compact_below) {
            return Err(MpcError::Config {
                field: "compact_below",
                reason: format!("expected 1..={}, got {}", LANES - 1, self.compact_below),
            });
        }
        if self.max_iter == 0 {
            return Err(MpcError::Config {
                field: "max_iter",
                reason: "expected >= 1, got 0".into(),
            });
        }
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(MpcError::Config {
                field: "eps",
                reason: format!("expected finite >= 0, got {}", self.eps),
            });
        }
        if self.rho_adapt_interval == 0 {
            return Err(MpcError::Config {
                field: "rho_adapt_interval",
                reason: "expected >= 1, got 0".into(),
            });
        }
        if !(self.rho_adapt_tolerance.is_finite() && self.rho_adapt_tolerance > 1.0) {
            return Err(MpcError::Config {
                field: "rho_adapt_tolerance",
                reason: format!("expected finite > 1, got {}", self.rho_adapt_tolerance),
            });
        }
        if !(self.relaxation > 0.0 && self.relaxation < 2.0) {
            return Err(MpcError::Config {
                field: "relaxation",
                reason: format!("expected in (0, 2), got {}", self.relaxation),
            });
        }
        for (field, rounds) in [
            ("polish_rounds", self.polish_rounds),
            ("final_polish_rounds", self.final_polish_rounds),
        ] {
            if rounds > 1000 {
                return Err(MpcError::Config {
                    field,
                    reason: format!("expected 0..=1000, got {rounds}"),
                });
            }
        }
        if !(self.restart_eta > 0.0 && self.restart_eta <= 1.0) {
            return Err(MpcError::Config {
                field: "restart_eta",
                reason: format!("expected in (0, 1], got {}", self.restart_eta),
            });
        }
        Ok(())
    }
}

/// How to initialise the ADMM iterates of a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarmStart {
    /// All iterates start at zero.
    Cold,
    /// Previous solution of the env shifted by one stage; the new last stage holds the input of
    /// the stage before and carries the state along the new problem's last-stage dynamics (the
    /// duals are repeated). Envs without a previous solution start cold.
    Shifted,
    /// Previous solution of the env, not shifted (re-solving the same problem).
    Unshifted,
}

/// Problem dimensions shared by a solver and its batches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Dims {
    nx: usize,
    nu: usize,
    n: usize,
}

impl Dims {
    fn nb(&self) -> usize {
        self.nx + self.nu
    }
}

/// Iterate slots inside one iterate set: z, v, θ, β, each `n * nb` lanes. The third scaled
/// dual λ (of z_{k+1} − v_k = Ā_k x̄_k + ē_k) is not stored: the v step makes it −β exactly
/// (its optimality condition v − b = z − v − c), and extrapolation keeps λ̂ = −β̂.
const SLOT_Z: usize = 0;
const SLOT_V: usize = 1;
const SLOT_TH: usize = 2;
const SLOT_BE: usize = 3;
const SLOTS: usize = 4;

/// Persistent per-block warm start.
#[derive(Clone, Debug)]
struct WarmBlock<T: Real> {
    /// Scaled iterates z, v, θ, β of the last solve (λ = −β).
    y: Vec<Lane<T>>,
    /// Lane has a stored solution.
    valid: [bool; LANES],
    /// ρ of each lane at the end of its last solve (the duals in `y` are scaled by it).
    rho: Lane<T>,
}

/// The batched π^n MPC solver for `num_envs` problems of fixed dimensions, in precision `T`.
///
/// Keeps per-env warm starts between calls. `solve` validates the batch (dimension errors are
/// `Err`); non-convergence and NaN are per-env statuses.
#[derive(Debug)]
pub struct PiMpcSolver<T: Real> {
    settings: PiMpcSettings,
    dims: Dims,
    num_envs: usize,
    warm: Vec<WarmBlock<T>>,
    solutions: Vec<EnvSolution>,
    /// `solutions[env]` is a plan of this env's last solve (the polish's first guess).
    has_plan: Vec<bool>,
}

impl<T: Real> PiMpcSolver<T> {
    /// Creates a solver for `num_envs` problems with state dim `nx`, input dim `nu`, horizon
    /// `horizon_steps`.
    pub fn new(
        settings: PiMpcSettings,
        num_envs: usize,
        nx: usize,
        nu: usize,
        horizon_steps: usize,
    ) -> Result<Self, MpcError> {
        settings.validate()?;
        for (field, v) in [("nx", nx), ("nu", nu), ("horizon_steps", horizon_steps)] {
            if v == 0 {
                return Err(MpcError::Config {
                    field,
                    reason: "expected >= 1, got 0".into(),
                });
            }
        }
        let dims = Dims {
            nx,
            nu,
            n: horizon_steps,
        };
        let blocks = num_envs.div_ceil(LANES);
        let warm = (0..blocks)
            .map(|_| WarmBlock {
                y: vec![[T::ZERO; LANES]; SLOTS * horizon_steps * dims.nb()],
                valid: [false; LANES],
                rho: [T::ZERO; LANES],
            })
            .collect();
        let solutions = (0..num_envs)
            .map(|_| EnvSolution {
                status: SolveStatus::MaxIterations,
                iterations: 0,
                residual: 0.0,
                u: vec![vec![0.0; nu]; horizon_steps],
                x: vec![vec![0.0; nx]; horizon_steps],
                polish_rounds: 0,
            })
            .collect();
        Ok(Self {
            settings,
            dims,
            num_envs,
            warm,
            solutions,
            has_plan: vec![false; num_envs],
        })
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Current settings.
    pub fn settings(&self) -> &PiMpcSettings {
        &self.settings
    }

    /// Replaces the settings (warm starts are kept).
    pub fn set_settings(&mut self, settings: PiMpcSettings) -> Result<(), MpcError> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// Forgets the warm start of env `env`.
    pub fn reset_env(&mut self, env: usize) -> Result<(), MpcError> {
        if env >= self.num_envs {
            return Err(MpcError::EnvIndex {
                index: env,
                num_envs: self.num_envs,
            });
        }
        if let Some(h) = self.has_plan.get_mut(env) {
            *h = false;
        }
        if let Some(w) = self.warm.get_mut(env / LANES) {
            if let Some(v) = w.valid.get_mut(env % LANES) {
                *v = false;
            }
            for y in &mut w.y {
                if let Some(slot) = y.get_mut(env % LANES) {
                    *slot = T::ZERO;
                }
            }
        }
        Ok(())
    }

    /// Forgets all warm starts.
    pub fn reset_all(&mut self) {
        for w in &mut self.warm {
            w.valid = [false; LANES];
        }
        self.has_plan.fill(false);
    }

    /// Solutions of the last solve.
    pub fn solutions(&self) -> &[EnvSolution] {
        &self.solutions
    }

    /// Solves all problems (one per env) and returns the per-env solutions.
    ///
    /// Errors: wrong env count, dims differing from the solver's, or invalid problems (the
    /// message names the field, env and stage).
    pub fn solve(
        &mut self,
        problems: &[MpcProblem],
        warm: WarmStart,
    ) -> Result<&[EnvSolution], MpcError> {
        if problems.len() != self.num_envs {
            return Err(MpcError::EnvCount {
                what: "PiMpcSolver::solve",
                expected: self.num_envs,
                got: problems.len(),
            });
        }
        if let Some(p0) = problems.first() {
            for (field, expected, got) in [
                ("nx", self.dims.nx, p0.nx),
                ("nu", self.dims.nu, p0.nu),
                ("horizon_steps", self.dims.n, p0.horizon_steps),
            ] {
                if expected != got {
                    return Err(MpcError::BatchMismatch {
                        env: 0,
                        field,
                        expected,
                        got,
                    });
                }
            }
        }
        validate_slice(problems)?;
        check_cone_layout(problems)?;
        let dims = self.dims;
        let settings = self.settings;
        let groups: Vec<usize> = problems
            .first()
            .and_then(|p| p.cones.as_ref())
            .map(|c| c.groups.iter().map(|g| g.first_input).collect())
            .unwrap_or_default();
        let cone_kind = problems
            .first()
            .and_then(|p| p.cones.as_ref())
            .map(|c| c.kind);
        let compact = settings.compact && settings.eps > 0.0;
        let new_scratch = || Scratch::<T>::new(dims, groups.len(), settings.portable_kernels);
        let rho0 = T::from_f64(settings.rho);
        let skip = self.polish(problems, warm);
        // Round 1: the env blocks in order, warm-started in place. With compaction a block
        // stops once half of its lanes have finished and hands its running lanes on.
        let exit_first = if compact && self.warm.len() > 1 {
            settings.compact_below
        } else {
            0
        };
        let mut pending: Vec<LaneState<T>> = self
            .warm
            .par_iter_mut()
            .zip(self.solutions.par_chunks_mut(LANES))
            .zip(problems.par_chunks(LANES))
            .zip(skip.par_chunks(LANES))
            .enumerate()
            .map_init(new_scratch, |scratch, (bi, (((wb, out), probs), skip))| {
                if skip.iter().all(|&s| s) {
                    return Vec::new();
                }
                let refs: Vec<&MpcProblem> = probs.iter().collect();
                let mut rho = splat(rho0);
                if settings.adaptive_rho && warm != WarmStart::Cold {
                    for l in 0..LANES {
                        if wb.valid[l] && wb.rho[l] > T::ZERO {
                            rho[l] = wb.rho[l];
                        }
                    }
                }
                let mut ctl = scratch.start_block(&settings, &groups, &refs, rho);
                for (l, &s) in skip.iter().enumerate() {
                    if s && let Some(d) = ctl.done.get_mut(l) {
                        *d = true;
                    }
                }
                // the lanes' previous solutions lend their vectors to the new ones (a lane
                // that is polished keeps its new solution where it is)
                for ((r, o), &s) in scratch.recycle.iter_mut().zip(out.iter_mut()).zip(skip) {
                    if !s {
                        std::mem::swap(r, o);
                    }
                }
                scratch.init_from_warm(wb, warm, &ctl);
                // a block with polished lanes hands its ADMM lanes on before iterating: the
                // later rounds pack them with the other blocks' (their arithmetic is that of an
                // uninterrupted solve either way)
                if !skip.iter().any(|&s| s) {
                    scratch.run(&settings, &groups, cone_kind, &refs, &mut ctl, exit_first);
                }
                let mut left = Vec::new();
                for l in 0..refs.len() {
                    if skip.get(l).copied().unwrap_or(false) {
                        continue;
                    }
                    match scratch.fin.get_mut(l).and_then(Option::take) {
                        Some(f) => {
                            store_lane(wb, l, f.y.as_deref(), f.rho);
                            if let Some(o) = out.get_mut(l) {
                                *o = f.sol;
                            }
                        }
                        None => left.push(scratch.save_lane(l, bi * LANES + l, &ctl)),
                    }
                }
                left
            })
            .flatten()
            .collect();
        // Later rounds: the still-running envs re-packed into full blocks, resumed from their
        // exact iterate and acceleration state (their arithmetic is that of an uninterrupted
        // solve), until every env has stopped.
        while !pending.is_empty() {
            let blocks = pending.len().div_ceil(LANES);
            let exit_at = if compact && blocks > 1 {
                settings.compact_below
            } else {
                0
            };
            let results: Vec<RoundOut<T>> = pending
                .par_chunks(LANES)
                .map_init(new_scratch, |scratch, chunk| {
                    let refs: Vec<&MpcProblem> =
                        chunk.iter().filter_map(|st| problems.get(st.env)).collect();
                    let mut rho = splat(rho0);
                    for (r, st) in rho.iter_mut().zip(chunk) {
                        *r = st.rho;
                    }
                    let mut ctl = scratch.start_block(&settings, &groups, &refs, rho);
                    scratch.init_from_states(chunk, &mut ctl);
                    scratch.run(&settings, &groups, cone_kind, &refs, &mut ctl, exit_at);
                    let mut done = Vec::new();
                    let mut left = Vec::new();
                    for (l, st) in chunk.iter().enumerate() {
                        match scratch.fin.get_mut(l).and_then(Option::take) {
                            Some(f) => done.push((st.env, f)),
                            None => left.push(scratch.save_lane(l, st.env, &ctl)),
                        }
                    }
                    (done, left)
                })
                .collect();
            pending = Vec::new();
            for (done, left) in results {
                for (env, f) in done {
                    if let Some(wb) = self.warm.get_mut(env / LANES) {
                        store_lane(wb, env % LANES, f.y.as_deref(), f.rho);
                    }
                    if let Some(o) = self.solutions.get_mut(env) {
                        *o = f.sol;
                    }
                }
                pending.extend(left);
            }
        }
        self.final_polish(problems, &skip);
        for (h, s) in self.has_plan.iter_mut().zip(&self.solutions) {
            *h = s.status != SolveStatus::NumericalError;
        }
        Ok(&self.solutions)
    }

    /// The active-set polish after ADMM (`PiMpcSettings::final_polish_rounds`): each env that
    /// ADMM solved in this call (`skip`: those the warm polish solved) starts from the active
    /// set of its ADMM inputs; the envs whose KKT conditions then hold get the exact solution.
    fn final_polish(&mut self, problems: &[MpcProblem], skip: &[bool]) {
        use crate::polish::{active_set_with, polish_batch, polishable};
        let rounds = self.settings.final_polish_rounds;
        if rounds == 0 {
            return;
        }
        let starts: Vec<_> = problems
            .par_iter()
            .zip(self.solutions.par_iter())
            .zip(skip.par_iter())
            .map(|((p, s), &polished)| {
                if polished || s.status == SolveStatus::NumericalError || !polishable(p) {
                    return None;
                }
                let guess = |k: usize| s.u.get(k).map(Vec::as_slice).unwrap_or(&[]);
                Some(active_set_with(p, guess, POLISH_GUESS_TOL))
            })
            .collect();
        let polished = polish_batch(problems, &starts, rounds, POLISH_TOL);
        self.solutions
            .par_iter_mut()
            .zip(polished.into_par_iter())
            .for_each(|(o, pol)| {
                if let Some(pol) = pol.filter(|p| p.optimal) {
                    o.status = SolveStatus::Solved;
                    o.residual = 0.0;
                    o.u = pol.u;
                    o.x = pol.x;
                    o.polish_rounds = pol.rounds;
                }
            });
    }

    /// The active-set polish of a warm-started solve (`PiMpcSettings::polish_rounds`): writes
    /// the solutions of the envs it solved and returns which envs those are (ADMM skips them).
    fn polish(&mut self, problems: &[MpcProblem], warm: WarmStart) -> Vec<bool> {
        use crate::polish::{active_set_with, polish_batch, polishable};
        let mut skip = vec![false; self.num_envs];
        let rounds = self.settings.polish_rounds;
        if rounds == 0 || warm == WarmStart::Cold {
            return skip;
        }
        let starts: Vec<_> = problems
            .par_iter()
            .enumerate()
            .map(|(env, p)| {
                if !(self.has_plan.get(env).copied().unwrap_or(false) && polishable(p)) {
                    return None;
                }
                let prev = &self.solutions.get(env)?.u;
                let shift = usize::from(warm == WarmStart::Shifted);
                // stage k's guess: the plan's stage k + shift, its last stage held
                let guess = |k: usize| {
                    prev.get(k + shift)
                        .or(prev.last())
                        .map(Vec::as_slice)
                        .unwrap_or(&[])
                };
                let mut set = active_set_with(p, guess, POLISH_GUESS_TOL);
                if warm == WarmStart::Shifted {
                    held_stage_guess(&mut set, p.nu);
                }
                Some(set)
            })
            .collect();
        let polished = polish_batch(problems, &starts, rounds, POLISH_TOL);
        // (in parallel: replacing a plan frees the old one's vectors)
        self.solutions
            .par_iter_mut()
            .zip(skip.par_iter_mut())
            .zip(polished.into_par_iter())
            .for_each(|((o, s), pol)| {
                if let Some(pol) = pol.filter(|p| p.optimal) {
                    *s = true;
                    *o = EnvSolution {
                        status: SolveStatus::Solved,
                        iterations: 0,
                        residual: 0.0,
                        u: pol.u,
                        x: pol.x,
                        polish_rounds: pol.rounds,
                    };
                }
            });
        // the stored ADMM iterate is older than a polished plan: no ADMM warm start from it
        self.warm
            .par_iter_mut()
            .zip(skip.par_chunks(LANES))
            .for_each(|(wb, lanes)| {
                for (l, _) in lanes.iter().enumerate().filter(|(_, s)| **s) {
                    store_lane(wb, l, None, T::ZERO);
                }
            });
        skip
    }
}

/// The shifted guess's last stage holds the input of the stage before; an input that was forced
/// there (equal bounds, e.g. a swing foot's force) and is not forced at the last stage (the foot
/// lands) held its forced value, which says nothing about the new stage: it starts free.
/// Measured on the bench's closed loop (1024 envs): mean rounds 2.26 → 2.03.
fn held_stage_guess(set: &mut [crate::polish::BoundState], nu: usize) {
    use crate::polish::BoundState;
    let n = set.len() / nu.max(1);
    if n < 2 {
        return;
    }
    for j in 0..nu {
        let (before, last) = ((n - 2) * nu + j, (n - 1) * nu + j);
        if set.get(before) == Some(&BoundState::Equal)
            && let Some(s) = set.get_mut(last)
            && *s != BoundState::Equal
        {
            *s = BoundState::Free;
        }
    }
}

/// All envs of a batch must share the cone kind and group layout (μ may differ).
fn check_cone_layout(problems: &[MpcProblem]) -> Result<(), MpcError> {
    let Some(first) = problems.first() else {
        return Ok(());
    };
    let layout = |p: &MpcProblem| {
        p.cones.as_ref().map(|c| {
            (
                c.kind,
                c.groups.iter().map(|g| g.first_input).collect::<Vec<_>>(),
            )
        })
    };
    let l0 = layout(first);
    for (env, p) in problems.iter().enumerate().skip(1) {
        if layout(p) != l0 {
            return Err(MpcError::Value {
                env,
                field: "cones",
                stage: None,
                index: 0,
                reason: "all envs of a batch must share the cone kind and group layout (first_input); mu may differ".into(),
            });
        }
    }
    Ok(())
}

/// The ADMM iteration compiled with AVX2 and FMA enabled (LLVM then vectorises the lane loops
/// to 256-bit FMAs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn iterate_avx2_fma<T: Real, const SPLIT: bool>(
    s: &mut Scratch<T>,
    rho: &Lane<T>,
    coef: &Lane<T>,
    relax: Option<T>,
    groups: &[usize],
    cone_kind: Option<ConeKind>,
) -> Sums<T> {
    s.iterate_impl::<Fused, SPLIT>(rho, coef, relax, groups, cone_kind)
}

/// The setup (factors, dense inverses) compiled with AVX2 enabled; it uses no fused
/// multiply-add, so its results are those of the portable build bit for bit.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn factor_avx2<T: Real>(s: &mut Scratch<T>, rho: &Lane<T>) {
    s.factor_impl(rho);
}

/// The extrapolated iterate ĥ = c + coef ∘ (c − p) (Nesterov, lane-wise, separately rounded)
/// of one stage: its `SLOTS` slots of `nb` lanes from `cur` and `prev` (slot-major, `slot_len`
/// lanes per slot) into `ring`.
#[inline(always)]
fn fill_hat<T: Real>(
    ring: &mut [Lane<T>],
    cur: &[Lane<T>],
    prev: &[Lane<T>],
    coef: &Lane<T>,
    stage: usize,
    slot_len: usize,
    nb: usize,
) {
    for (slot, h) in ring.chunks_exact_mut(nb).enumerate().take(SLOTS) {
        let src = slot * slot_len + stage * nb;
        for ((hi, c), p) in h
            .iter_mut()
            .zip(&cur[src..src + nb])
            .zip(&prev[src..src + nb])
        {
            let (c, p) = (*c, *p);
            *hi = lanes(|l| c[l] + coef[l] * (c[l] - p[l]));
        }
    }
}

/// Output rows of one stage's new iterate (z, v, θ, β).
struct Rows<'a, T: Real> {
    z: &'a mut [Lane<T>],
    v: &'a mut [Lane<T>],
    th: &'a mut [Lane<T>],
    be: &'a mut [Lane<T>],
}

/// One stage's extrapolated iterate (ẑ, v̂, θ̂, β̂).
struct HatRows<'a, T: Real> {
    z: &'a [Lane<T>],
    v: &'a [Lane<T>],
    th: &'a [Lane<T>],
    be: &'a [Lane<T>],
}

/// Row `i` of the (z, v) step's inputs a = x̄_{s+1} + θ̂, b = B̄_sΔu_s + β̂ and
/// c = Ā_s x̄_s + ē_s − λ̂ (λ̂ = −β̂) from the row's x̄_{s+1} entry `x`, the matrix parts `cm`
/// (of Ā_s x̄_s + ē_s) and `bm` (of B̄_sΔu_s), relaxed with (α, 1 − α) if given.
#[inline(always)]
fn abc<T: Real>(
    x: Lane<T>,
    cm: Lane<T>,
    bm: Lane<T>,
    hat: &HatRows<'_, T>,
    i: usize,
    one_minus: Option<(T, T)>,
) -> (Lane<T>, Lane<T>, Lane<T>) {
    let (hz, hv, hth, hbe) = (hat.z[i], hat.v[i], hat.th[i], hat.be[i]);
    match one_minus {
        None => (
            lanes(|l| x[l] + hth[l]),
            lanes(|l| bm[l] + hbe[l]),
            lanes(|l| cm[l] + hbe[l]),
        ),
        Some((al, bl)) => (
            lanes(|l| (al * x[l] + bl * hz[l]) + hth[l]),
            lanes(|l| (al * bm[l] + bl * hv[l]) + hbe[l]),
            lanes(|l| (al * cm[l] + bl * (hz[l] - hv[l])) + hbe[l]),
        ),
    }
}

/// One stage's rows of the new iterate's slots z, v, θ, β.
type SlotRowsMut<'a, T> = (
    &'a mut [Lane<T>],
    &'a mut [Lane<T>],
    &'a mut [Lane<T>],
    &'a mut [Lane<T>],
);

/// Finishes row `i` of a stage once its copy z is projected: v = (z + b − c)/2 (the v step's
/// optimality condition v − b = z − v − c makes the third dual λ = z − v − c equal to −β, so
/// λ is never stored and Δλ = −Δβ), θ = a − z, β = b − v, and the row's squared changes
/// against the extrapolated point into `sums`.
#[inline(always)]
fn finish_row<T: Real, const SPLIT: bool>(
    i: usize,
    z: Lane<T>,
    (a, b, c): (Lane<T>, Lane<T>, Lane<T>),
    hat: &HatRows<'_, T>,
    (oz, ov, oth, obe): SlotRowsMut<'_, T>,
    sums: &mut Sums<T>,
    half: T,
) {
    let (hzi, hvi, hthi, hbei) = (hat.z[i], hat.v[i], hat.th[i], hat.be[i]);
    let (mut v, mut th, mut be) = ([T::ZERO; LANES], [T::ZERO; LANES], [T::ZERO; LANES]);
    for l in 0..LANES {
        v[l] = (z[l] + b[l] - c[l]) * half;
        th[l] = a[l] - z[l];
        be[l] = b[l] - v[l];
        let dz = z[l] - hzi[l];
        let dv = v[l] - hvi[l];
        let dth = th[l] - hthi[l];
        let dbe = be[l] - hbei[l];
        let dzv = dz - dv;
        let p = dth * dth + dbe * dbe + dbe * dbe;
        sums.total[l] += p + dz * dz + dv * dv + dzv * dzv;
        if SPLIT {
            sums.prim[l] += p;
            sums.dual[l] += dz * dz + dv * dv + dzv * dzv;
        }
    }
    oz[i] = z;
    ov[i] = v;
    oth[i] = th;
    obe[i] = be;
}

/// Packed lower-triangle length.
fn tri(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Per-worker working set of one block.
struct Scratch<T: Real> {
    d: Dims,
    /// AVX2 + FMA available (run-time detection).
    fma: bool,
    /// The x̄ step through the low-rank (Woodbury) form of H_k ([`StepForm::LowRank`]).
    low_rank: bool,
    /// The Δu step through the low-rank (Woodbury) form of M_k ([`PiMpcSettings::input_step`]).
    low_rank_u: bool,
    ngroups: usize,
    // scaling
    sx: Vec<Lane<T>>, // nb: x̄ = s ∘ x̃
    // data (scaled)
    a: Vec<Lane<T>>,     // n * nx * nx
    b: Vec<Lane<T>>,     // n * nx * nu
    e: Vec<Lane<T>>,     // n * nx
    qlin: Vec<Lane<T>>,  // n * nb, linear cost of x̄_{s+1}
    qdiag: Vec<Lane<T>>, // n * nb, diagonal cost of x̄_{s+1}
    wrate: Vec<Lane<T>>, // nu
    at: Vec<Lane<T>>,    // n * nx * nx, A_kᵀ (row-major)
    bt: Vec<Lane<T>>,    // n * nu * nx, B_kᵀ (row-major)
    hinv: Vec<Lane<T>>,  // (n-1) * nb * nb, dense H_k
    minv: Vec<Lane<T>>,  // n * nu * nu, dense ρ(W_Δu + ρB̄ᵀB̄)⁻¹
    lh: Vec<Lane<T>>,    // (n-1) * tri(nb)
    dh: Vec<Lane<T>>,    // (n-1) * nb (inverse diagonal of the factor)
    hn: Vec<Lane<T>>,    // nb, inverse of the terminal diagonal
    wd: Vec<Lane<T>>,    // (n-1) * nb, D_k⁻¹ of the low-rank x̄ step
    sinv: Vec<Lane<T>>,  // (n-1) * nx * nx, dense −S_k⁻¹ of the low-rank x̄ step
    ls: Vec<Lane<T>>,    // tri(nx), a low-rank step's factor (setup)
    ds: Vec<Lane<T>>,    // nx (setup)
    lm: Vec<Lane<T>>,    // n * tri(nu)
    dm: Vec<Lane<T>>,    // n * nu
    wdu: Vec<Lane<T>>,   // nu, ρD_u⁻¹ of the low-rank Δu step
    sinvu: Vec<Lane<T>>, // n * nx * nx, dense −(ρS_k)⁻¹ of the low-rank Δu step
    lo: Vec<Lane<T>>,    // n * nb
    hi: Vec<Lane<T>>,    // n * nb
    mu: Vec<Lane<T>>,    // ngroups
    xbar0: Vec<Lane<T>>, // nb
    // iterates
    cur: Vec<Lane<T>>,
    prev: Vec<Lane<T>>,
    /// The extrapolated iterate of two stages (a ring the sweep of `iterate` fills).
    hat: Vec<Lane<T>>,
    xbar: Vec<Lane<T>>, // n * nb: x̄_{s+1}
    du: Vec<Lane<T>>,   // n * nu
    t1: Vec<Lane<T>>,   // nb
    t2: Vec<Lane<T>>,   // nb
    t3: Vec<Lane<T>>,   // nb
    /// Rows of x̄ that belong to a cone group (set at the start of each iteration).
    cone_row: Vec<bool>, // nb
    mat: Vec<Lane<T>>,  // nb * nb (setup)
    // nonzero patterns of the block (union over lanes and stages) and the packed nonzeros
    pa: Pattern,
    pat: Pattern,
    pb: Pattern,
    pbt: Pattern,
    pminv: Pattern,
    phinv: Pattern,
    psinv: Pattern,
    psinvu: Pattern,
    ap: Vec<Lane<T>>,
    atp: Vec<Lane<T>>,
    bp: Vec<Lane<T>>,
    btp: Vec<Lane<T>>,
    minvp: Vec<Lane<T>>,
    hinvp: Vec<Lane<T>>,
    sinvp: Vec<Lane<T>>,
    sinvup: Vec<Lane<T>>,
    /// Lanes stopped in the current `run`.
    fin: Vec<Option<Finished<T>>>,
    /// Per lane, a previous solution whose vectors a stopping lane's solution is written
    /// into (the solve hands its old solutions in: no allocation per env and stage).
    recycle: Vec<EnvSolution>,
}

/// How the kernels compute a·b + c: separately rounded (portable baseline) or fused (only
/// inside the AVX2+FMA kernels, where `mul_add` is one instruction).
trait Madd: Sized {
    fn madd<T: Real>(a: T, b: T, c: T) -> T;

    /// y += M_stage x ([`mat_acc_body`] with this multiply-add).
    #[inline(always)]
    fn mat_acc<T: Real>(
        y: &mut [Lane<T>],
        pat: &Pattern,
        packed: &[Lane<T>],
        dense: &[Lane<T>],
        stage: usize,
        x: &[Lane<T>],
    ) {
        mat_acc_body::<T, Self>(y, pat, packed, dense, stage, x);
    }
}

/// a·b + c with two roundings.
struct Plain;
impl Madd for Plain {
    #[inline(always)]
    fn madd<T: Real>(a: T, b: T, c: T) -> T {
        a * b + c
    }
}

/// Fused multiply-add.
#[cfg(target_arch = "x86_64")]
struct Fused;
#[cfg(target_arch = "x86_64")]
impl Madd for Fused {
    #[inline(always)]
    fn madd<T: Real>(a: T, b: T, c: T) -> T {
        a.mul_add(b, c)
    }

    /// One shared out-of-line copy instead of one inlined copy per call site: inlined, the
    /// unrolled kernels of every width at every call made the iteration ≈ 280 KB of code.
    /// Out of line the solve is as fast and a binary that instantiates the solver compiles
    /// ≈ 7× faster (`mpc/README.md`, design decision 19).
    #[inline(always)]
    fn mat_acc<T: Real>(
        y: &mut [Lane<T>],
        pat: &Pattern,
        packed: &[Lane<T>],
        dense: &[Lane<T>],
        stage: usize,
        x: &[Lane<T>],
    ) {
        #[allow(unsafe_code)]
        // SAFETY: `Fused` kernels run only inside `iterate_avx2_fma`, which is entered only
        // if AVX2 and FMA were detected at run time.
        unsafe {
            mat_acc_avx2::<T>(y, pat, packed, dense, stage, x)
        }
    }
}

/// [`mat_acc_body`] with fused multiply-adds, compiled once for AVX2 + FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline(never)]
fn mat_acc_avx2<T: Real>(
    y: &mut [Lane<T>],
    pat: &Pattern,
    packed: &[Lane<T>],
    dense: &[Lane<T>],
    stage: usize,
    x: &[Lane<T>],
) {
    mat_acc_body::<T, Fused>(y, pat, packed, dense, stage, x);
}

/// A lane built element by element in registers (then stored whole, so the lane loops of the
/// kernels vectorise instead of storing element by element through possibly aliased slices).
#[inline(always)]
fn lanes<T: Real>(f: impl Fn(usize) -> T) -> Lane<T> {
    let mut o = [T::ZERO; LANES];
    for (l, v) in o.iter_mut().enumerate() {
        *v = f(l);
    }
    o
}

#[inline(always)]
fn splat<T: Real>(v: T) -> Lane<T> {
    [v; LANES]
}

/// The next stage's extrapolated ẑ_{k+1}, v̂_k, β̂_k rows that [`state_rhs`] reads.
type NextRows<'a, T> = (&'a [Lane<T>], &'a [Lane<T>], &'a [Lane<T>]);

/// The x̄ step's right-hand side except the ρĀᵀ(…) term's state rows (the caller adds those
/// through Aᵀ, Bᵀ or folds them into the low-rank step): state rows q̄ + ρ(ẑ_k − θ̂_k), input
/// rows the same plus ρ(ẑ_{k+1} − v̂_k − β̂_k) (Āᵀ's identity block).
#[inline(always)]
fn state_rhs<T: Real>(
    rhs: &mut [Lane<T>],
    nx: usize,
    q: &[Lane<T>],
    (z, th): (&[Lane<T>], &[Lane<T>]),
    (z1, v, be): NextRows<'_, T>,
    rho: &Lane<T>,
) {
    let (rx, ru) = rhs.split_at_mut(nx);
    for (((o, qi), zi), ti) in rx.iter_mut().zip(q).zip(z).zip(th) {
        let (qi, zi, ti) = (*qi, *zi, *ti);
        *o = lanes(|l| qi[l] + rho[l] * (zi[l] - ti[l]));
    }
    for (((((o, qi), zi), ti), z1i), (vi, bi)) in ru
        .iter_mut()
        .zip(&q[nx..])
        .zip(&z[nx..])
        .zip(&th[nx..])
        .zip(&z1[nx..])
        .zip(v[nx..].iter().zip(&be[nx..]))
    {
        let (qi, zi, ti, z1i, vi, bi) = (*qi, *zi, *ti, *z1i, *vi, *bi);
        *o = lanes(|l| (qi[l] + rho[l] * (zi[l] - ti[l])) + rho[l] * (z1i[l] - vi[l] - bi[l]));
    }
}

/// y[i] += Σ_j m[i*cols + j] · x[j]. Rows are processed four at a time so four independent
/// FMA chains are in flight (each x[j] load is shared by the four rows).
#[inline(always)]
fn gemv_acc<T: Real, M: Madd>(y: &mut [Lane<T>], m: &[Lane<T>], x: &[Lane<T>], cols: usize) {
    let mut ych = y.chunks_exact_mut(4);
    let mut mch = m.chunks_exact(4 * cols);
    for (y4, m4) in (&mut ych).zip(&mut mch) {
        let (r0, rest) = m4.split_at(cols);
        let (r1, rest) = rest.split_at(cols);
        let (r2, r3) = rest.split_at(cols);
        let (mut a0, mut a1, mut a2, mut a3) = (y4[0], y4[1], y4[2], y4[3]);
        for ((((xj, m0), m1), m2), m3) in x.iter().zip(r0).zip(r1).zip(r2).zip(r3) {
            for l in 0..LANES {
                a0[l] = M::madd(m0[l], xj[l], a0[l]);
                a1[l] = M::madd(m1[l], xj[l], a1[l]);
                a2[l] = M::madd(m2[l], xj[l], a2[l]);
                a3[l] = M::madd(m3[l], xj[l], a3[l]);
            }
        }
        y4[0] = a0;
        y4[1] = a1;
        y4[2] = a2;
        y4[3] = a3;
    }
    for (yi, row) in ych
        .into_remainder()
        .iter_mut()
        .zip(mch.remainder().chunks_exact(cols))
    {
        let mut acc = *yi;
        for (mij, xj) in row.iter().zip(x) {
            for l in 0..LANES {
                acc[l] = M::madd(mij[l], xj[l], acc[l]);
            }
        }
        *yi = acc;
    }
}

/// [`gemv_acc`] for a symmetric matrix from its packed lower triangle `tri_vals`, entry (i, j)
/// at `tri_vals[idx[i·n + j]]`: the same values in the same order, so the same result bits.
#[inline(always)]
fn sym_gemv_acc<T: Real, M: Madd>(
    y: &mut [Lane<T>],
    tri_vals: &[Lane<T>],
    x: &[Lane<T>],
    idx: &[u32],
) {
    let cols = x.len();
    let mut ych = y.chunks_exact_mut(4);
    let mut ich = idx.chunks_exact(4 * cols);
    for (y4, i4) in (&mut ych).zip(&mut ich) {
        let (r0, rest) = i4.split_at(cols);
        let (r1, rest) = rest.split_at(cols);
        let (r2, r3) = rest.split_at(cols);
        let (mut a0, mut a1, mut a2, mut a3) = (y4[0], y4[1], y4[2], y4[3]);
        for ((((xj, &k0), &k1), &k2), &k3) in x.iter().zip(r0).zip(r1).zip(r2).zip(r3) {
            let (m0, m1, m2, m3) = (
                tri_vals[k0 as usize],
                tri_vals[k1 as usize],
                tri_vals[k2 as usize],
                tri_vals[k3 as usize],
            );
            for l in 0..LANES {
                a0[l] = M::madd(m0[l], xj[l], a0[l]);
                a1[l] = M::madd(m1[l], xj[l], a1[l]);
                a2[l] = M::madd(m2[l], xj[l], a2[l]);
                a3[l] = M::madd(m3[l], xj[l], a3[l]);
            }
        }
        y4[0] = a0;
        y4[1] = a1;
        y4[2] = a2;
        y4[3] = a3;
    }
    for (yi, row) in ych
        .into_remainder()
        .iter_mut()
        .zip(ich.remainder().chunks_exact(cols))
    {
        let mut acc = *yi;
        for (&k, xj) in row.iter().zip(x) {
            let mij = tri_vals[k as usize];
            for l in 0..LANES {
                acc[l] = M::madd(mij[l], xj[l], acc[l]);
            }
        }
        *yi = acc;
    }
}

/// −M⁻¹ of the symmetric positive definite n × n matrix `m` (n = `tmp.len()`) into `out`:
/// the Cholesky factor into `factor` (tri(n) and n lanes), then [`dense_inverse`], negated.
#[inline(always)]
fn neg_spd_inverse<T: Real>(
    m: &[Lane<T>],
    factor: (&mut [Lane<T>], &mut [Lane<T>]),
    out: &mut [Lane<T>],
    tmp: &mut [Lane<T>],
) {
    let (lp, dinv) = factor;
    chol_factor(m, tmp.len(), lp, dinv);
    dense_inverse(lp, dinv, out, tmp);
    for v in out.iter_mut() {
        let vi = *v;
        *v = lanes(|l| -vi[l]);
    }
}

/// Dense inverse (row-major, exactly symmetric) of L Lᵀ from its packed factor; `tmp` has
/// length n. Column j is the solve of L Lᵀ x = e_j restricted to rows ≥ j (the forward solve
/// of e_j is zero above j, and rows ≥ j of the backward solve do not depend on the rows
/// above), mirrored into row j: n³/3 multiply-adds instead of n³.
#[inline(always)]
fn dense_inverse<T: Real>(
    lp: &[Lane<T>],
    dinv: &[Lane<T>],
    out: &mut [Lane<T>],
    tmp: &mut [Lane<T>],
) {
    let n = tmp.len();
    for j in 0..n {
        for i in j..n {
            let row = &lp[tri(i)..tri(i) + i];
            let mut acc = if i == j {
                [T::ONE; LANES]
            } else {
                [T::ZERO; LANES]
            };
            for (lik, yk) in row[j..i].iter().zip(&tmp[j..i]) {
                for l in 0..LANES {
                    acc[l] -= lik[l] * yk[l];
                }
            }
            let d = dinv[i];
            for l in 0..LANES {
                acc[l] *= d[l];
            }
            tmp[i] = acc;
        }
        for i in (j..n).rev() {
            let d = dinv[i];
            let mut xv = tmp[i];
            for l in 0..LANES {
                xv[l] *= d[l];
            }
            tmp[i] = xv;
            let row = &lp[tri(i)..tri(i) + i];
            for (lik, xk) in row[j..i].iter().zip(&mut tmp[j..i]) {
                // through a local lane vector, so the lane loop is one vector operation
                let mut x = *xk;
                for l in 0..LANES {
                    x[l] -= lik[l] * xv[l];
                }
                *xk = x;
            }
        }
        for i in j..n {
            out[i * n + j] = tmp[i];
            out[j * n + i] = tmp[i];
        }
    }
}

#[inline(always)]
fn chol_factor<T: Real>(m: &[Lane<T>], n: usize, lp: &mut [Lane<T>], dinv: &mut [Lane<T>]) {
    let zero = [T::ZERO; LANES];
    for i in 0..n.min(dinv.len()) {
        let off_i = tri(i);
        if lp.len() < off_i + i + 1 {
            return;
        }
        // rows j < i lie before row i in the packed triangle
        let (done, rest) = lp.split_at_mut(off_i);
        let row_i = &mut rest[..=i];
        for j in 0..=i {
            let mut s = m.get(i * n + j).copied().unwrap_or(zero);
            let row_j = if j < i {
                &done[tri(j)..tri(j) + j]
            } else {
                &row_i[..i]
            };
            for (a, b) in row_i[..j].iter().zip(row_j) {
                for l in 0..LANES {
                    s[l] -= a[l] * b[l];
                }
            }
            if j == i {
                let mut d = zero;
                let mut di = zero;
                for l in 0..LANES {
                    // a non-positive pivot gives NaN: a numerical-error status for that lane
                    d[l] = s[l].sqrt();
                    di[l] = T::ONE / d[l];
                }
                row_i[i] = d;
                dinv[i] = di;
            } else {
                let dj = dinv[j];
                for l in 0..LANES {
                    s[l] *= dj[l];
                }
                row_i[j] = s;
            }
        }
    }
}

/// Exact projection of (px, py, pz) onto {|f_t| ≤ μ f_z (pyramid) or ‖f_t‖ ≤ μ f_z (SOC),
/// tlo ≤ f_z ≤ thi}: for fixed f_z = t the tangential part is a clip, and the remaining 1-D
/// function of t is convex and piecewise quadratic, so its minimiser is found in closed form
/// and clipped to [tlo, thi].
#[inline(always)]
fn project_cone<T: Real>(kind: ConeKind, px: T, py: T, pz: T, mu: T, tlo: T, thi: T) -> (T, T, T) {
    let two = T::ONE + T::ONE;
    match kind {
        ConeKind::SecondOrder => {
            let r = (px * px + py * py).sqrt();
            let tstar = if mu * pz >= r {
                pz
            } else {
                (pz + mu * r) / (T::ONE + mu * mu)
            };
            let t = tstar.max(tlo).min(thi);
            let lim = mu * t;
            if r > lim && r > T::ZERO {
                let s = lim / r;
                (px * s, py * s, t)
            } else {
                (px, py, t)
            }
        }
        ConeKind::Pyramid => {
            let (ax, ay) = (
                if px < T::ZERO { -px } else { px },
                if py < T::ZERO { -py } else { py },
            );
            let (a1, a2) = if ax >= ay { (ax, ay) } else { (ay, ax) };
            let t_both = (pz + mu * (a1 + a2)) / (T::ONE + two * mu * mu);
            let tstar = if mu * t_both < a2 {
                t_both
            } else {
                let t_one = (pz + mu * a1) / (T::ONE + mu * mu);
                if mu * t_one < a1 { t_one } else { pz }
            };
            let t = tstar.max(tlo).min(thi);
            let lim = mu * t;
            (px.max(-lim).min(lim), py.max(-lim).min(lim), t)
        }
    }
}

/// Nonzero pattern of a matrix shape shared by a block's stages and lanes (an entry is kept
/// if it is nonzero in any lane of any stage). Skipping an entry that is zero in every lane
/// changes no nonzero result (a product with an exact zero adds ±0), so each env's values do
/// not depend on its block neighbours' patterns; only the sign of an exact zero can, and
/// outputs are written as +0.
///
/// The kept rows are grouped by their number of nonzeros ([`RowGroup`]) so the product runs a
/// fixed-width, fully unrolled kernel over four rows at a time (four independent FMA chains in
/// flight instead of one short chain per row); each row still sums its entries in column
/// order starting from its old value, as the dense kernel does.
#[derive(Clone, Debug, Default)]
struct Pattern {
    /// Use the dense kernel (the pattern is more than 3/4 full).
    dense: bool,
    /// A dense symmetric matrix: its lower triangle is packed (tri(n) lanes per stage, row
    /// by row) and read through `sym_idx`, in the dense kernel's order ([`sym_gemv_acc`]).
    sym: bool,
    /// Per (row, column), the entry's offset within a stage's packed lower triangle.
    sym_idx: Vec<u32>,
    ncols: usize,
    /// Kept entries per stage.
    nnz: usize,
    /// Rows with the same number of nonzeros (rows without any are left out).
    groups: Vec<RowGroup>,
}

/// Rows of a [`Pattern`] with `width` nonzeros each.
#[derive(Clone, Debug, Default)]
struct RowGroup {
    width: usize,
    /// Offset of the group's values within a stage's packed values.
    start: usize,
    rows: Vec<usize>,
    /// Columns, `width` per row, in increasing order.
    cols: Vec<usize>,
}

impl Pattern {
    /// Detects the pattern of `stages` row-major `nrows × ncols` matrices stored back to back
    /// in `m` and packs their kept entries stage after stage (group by group, row by row) into
    /// `packed`. With `symmetric` (every stage's matrix is exactly symmetric, as
    /// [`dense_inverse`] writes it), a dense pattern packs only the lower triangles: the
    /// product reads the same values in the same order from ≈ half the memory.
    fn detect<T: Real>(
        m: &[Lane<T>],
        stages: usize,
        (nrows, ncols): (usize, usize),
        sparse: bool,
        symmetric: bool,
        packed: &mut Vec<Lane<T>>,
    ) -> Self {
        let size = nrows * ncols;
        let mut nz = vec![false; size];
        for st in m.chunks_exact(size.max(1)).take(stages) {
            for (f, v) in nz.iter_mut().zip(st) {
                // no short circuit: a branch-free lane compare
                *f |= v.iter().fold(false, |a, x| a | (*x != T::ZERO));
            }
        }
        let nnz = nz.iter().filter(|f| **f).count();
        let mut p = Pattern {
            dense: !sparse || 4 * nnz > 3 * size,
            sym: false,
            sym_idx: Vec::new(),
            ncols,
            nnz,
            groups: Vec::new(),
        };
        packed.clear();
        if p.dense && symmetric && nrows == ncols {
            let n = nrows;
            p.sym = true;
            p.nnz = tri(n);
            p.sym_idx = (0..n * n)
                .map(|e| {
                    let (r, c) = (e / n, e % n);
                    let (hi, lo) = if c <= r { (r, c) } else { (c, r) };
                    u32::try_from(tri(hi) + lo).unwrap_or(u32::MAX)
                })
                .collect();
            for st in m.chunks_exact(size.max(1)).take(stages) {
                for r in 0..n {
                    packed.extend_from_slice(st.get(r * n..r * n + r + 1).unwrap_or(&[]));
                }
            }
            return p;
        }
        if p.dense {
            return p;
        }
        let row_cols: Vec<Vec<usize>> = (0..nrows)
            .map(|r| {
                (0..ncols)
                    .filter(|&c| nz.get(r * ncols + c).copied().unwrap_or(false))
                    .collect()
            })
            .collect();
        let mut start = 0;
        for width in 1..=ncols {
            let rows: Vec<usize> = (0..nrows)
                .filter(|&r| row_cols.get(r).is_some_and(|c| c.len() == width))
                .collect();
            if rows.is_empty() {
                continue;
            }
            let cols: Vec<usize> = rows
                .iter()
                .flat_map(|&r| row_cols.get(r).cloned().unwrap_or_default())
                .collect();
            p.groups.push(RowGroup {
                width,
                start,
                rows,
                cols,
            });
            start += p.groups.last().map_or(0, |g| g.cols.len());
        }
        for st in m.chunks_exact(size.max(1)).take(stages) {
            for g in &p.groups {
                for (i, &r) in g.rows.iter().enumerate() {
                    for &c in g.cols.get(i * g.width..(i + 1) * g.width).unwrap_or(&[]) {
                        packed.push(st.get(r * ncols + c).copied().unwrap_or([T::ZERO; LANES]));
                    }
                }
            }
        }
        p
    }
}

/// y[r] += Σ_k v[r, k] x[c[r, k]] for the rows of one group of width `W`, four rows at a time.
#[inline(always)]
fn group_acc<T: Real, M: Madd, const W: usize>(
    y: &mut [Lane<T>],
    rows: &[usize],
    cols: &[usize],
    vals: &[Lane<T>],
    x: &[Lane<T>],
) {
    let mut rch = rows.chunks_exact(4);
    let mut cch = cols.chunks_exact(4 * W);
    let mut vch = vals.chunks_exact(4 * W);
    for ((r4, c4), v4) in (&mut rch).zip(&mut cch).zip(&mut vch) {
        let mut acc = [y[r4[0]], y[r4[1]], y[r4[2]], y[r4[3]]];
        for k in 0..W {
            for (q, a) in acc.iter_mut().enumerate() {
                let (xv, v) = (x[c4[q * W + k]], v4[q * W + k]);
                for l in 0..LANES {
                    a[l] = M::madd(v[l], xv[l], a[l]);
                }
            }
        }
        for (q, a) in acc.iter().enumerate() {
            y[r4[q]] = *a;
        }
    }
    for ((&r, c), v) in rch
        .remainder()
        .iter()
        .zip(cch.remainder().chunks_exact(W))
        .zip(vch.remainder().chunks_exact(W))
    {
        let mut a = y[r];
        for k in 0..W {
            let (xv, vk) = (x[c[k]], v[k]);
            for l in 0..LANES {
                a[l] = M::madd(vk[l], xv[l], a[l]);
            }
        }
        y[r] = a;
    }
}

/// [`group_acc`] for any width (groups wider than the unrolled kernels).
#[inline(always)]
fn group_acc_dyn<T: Real, M: Madd>(
    y: &mut [Lane<T>],
    g: &RowGroup,
    vals: &[Lane<T>],
    x: &[Lane<T>],
) {
    for ((&r, c), v) in g
        .rows
        .iter()
        .zip(g.cols.chunks_exact(g.width))
        .zip(vals.chunks_exact(g.width))
    {
        let mut a = y[r];
        for (vk, &ck) in v.iter().zip(c) {
            let xv = x[ck];
            for l in 0..LANES {
                a[l] = M::madd(vk[l], xv[l], a[l]);
            }
        }
        y[r] = a;
    }
}

/// y += M_stage x with the dense kernel or the packed nonzeros of `pat` (same summation order
/// per row: the dense row with its zero entries left out).
#[inline(always)]
fn mat_acc_body<T: Real, M: Madd>(
    y: &mut [Lane<T>],
    pat: &Pattern,
    packed: &[Lane<T>],
    dense: &[Lane<T>],
    stage: usize,
    x: &[Lane<T>],
) {
    if pat.sym {
        let vals = &packed[stage * pat.nnz..(stage + 1) * pat.nnz];
        sym_gemv_acc::<T, M>(y, vals, x, &pat.sym_idx);
    } else if pat.dense {
        let size = y.len() * pat.ncols;
        gemv_acc::<T, M>(y, &dense[stage * size..(stage + 1) * size], x, pat.ncols);
    } else {
        let vals = &packed[stage * pat.nnz..(stage + 1) * pat.nnz];
        for g in &pat.groups {
            let v = &vals[g.start..g.start + g.cols.len()];
            match g.width {
                1 => group_acc::<T, M, 1>(y, &g.rows, &g.cols, v, x),
                2 => group_acc::<T, M, 2>(y, &g.rows, &g.cols, v, x),
                3 => group_acc::<T, M, 3>(y, &g.rows, &g.cols, v, x),
                4 => group_acc::<T, M, 4>(y, &g.rows, &g.cols, v, x),
                5 => group_acc::<T, M, 5>(y, &g.rows, &g.cols, v, x),
                6 => group_acc::<T, M, 6>(y, &g.rows, &g.cols, v, x),
                _ => group_acc_dyn::<T, M>(y, g, v, x),
            }
        }
    }
}

impl<T: Real> Scratch<T> {
    /// Detects the block's nonzero patterns and packs A, Aᵀ, B, Bᵀ and the per-stage inverses.
    fn pack(&mut self, sparse: bool) {
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.n);
        self.pa = Pattern::detect(&self.a, n, (nx, nx), sparse, false, &mut self.ap);
        self.pat = Pattern::detect(&self.at, n, (nx, nx), sparse, false, &mut self.atp);
        self.pb = Pattern::detect(&self.b, n, (nx, nu), sparse, false, &mut self.bp);
        self.pbt = Pattern::detect(&self.bt, n, (nu, nx), sparse, false, &mut self.btp);
        self.pack_inverses(sparse);
    }

    /// Packs the Δu step's per-stage inverse: ρM_k⁻¹ (dense step) or −(ρS_k)⁻¹ (low-rank
    /// step); the other is left empty.
    fn pack_input_inverse(&mut self, sparse: bool) {
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.n);
        if self.low_rank_u {
            self.psinvu = Pattern::detect(&self.sinvu, n, (nx, nx), sparse, true, &mut self.sinvup);
            self.pminv = Pattern::default();
            self.minvp.clear();
        } else {
            self.pminv = Pattern::detect(&self.minv, n, (nu, nu), sparse, true, &mut self.minvp);
            self.psinvu = Pattern::default();
            self.sinvup.clear();
        }
    }

    /// Packs the x̄ step's per-stage inverse: H_k (dense step) or −S_k⁻¹ (low-rank step); the
    /// other is left empty.
    fn pack_state_inverse(&mut self, sparse: bool) {
        let (nx, n, nb) = (self.d.nx, self.d.n, self.d.nb());
        let stages = n.saturating_sub(1);
        if self.low_rank {
            self.psinv =
                Pattern::detect(&self.sinv, stages, (nx, nx), sparse, true, &mut self.sinvp);
            self.phinv = Pattern::default();
            self.hinvp.clear();
        } else {
            self.phinv =
                Pattern::detect(&self.hinv, stages, (nb, nb), sparse, true, &mut self.hinvp);
            self.psinv = Pattern::default();
            self.sinvp.clear();
        }
    }

    /// Re-packs the per-stage inverses after a refactorisation (A, B and their patterns do
    /// not depend on ρ).
    fn pack_inverses(&mut self, sparse: bool) {
        self.pack_input_inverse(sparse);
        self.pack_state_inverse(sparse);
    }

    fn new(d: Dims, ngroups: usize, portable: bool) -> Self {
        let (nx, nu, n, nb) = (d.nx, d.nu, d.n, d.nb());
        let z = || [T::ZERO; LANES];
        let v = |len: usize| vec![z(); len];
        #[cfg(target_arch = "x86_64")]
        let fma = !portable
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma");
        #[cfg(not(target_arch = "x86_64"))]
        let fma = {
            let _ = portable;
            false
        };
        Self {
            d,
            fma,
            low_rank: true,
            low_rank_u: true,
            ngroups,
            sx: v(nb),
            a: v(n * nx * nx),
            b: v(n * nx * nu),
            e: v(n * nx),
            qlin: v(n * nb),
            qdiag: v(n * nb),
            wrate: v(nu),
            at: v(n * nx * nx),
            bt: v(n * nu * nx),
            hinv: v(n.saturating_sub(1) * nb * nb),
            minv: v(n * nu * nu),
            lh: v(n.saturating_sub(1) * tri(nb)),
            dh: v(n.saturating_sub(1) * nb),
            hn: v(nb),
            wd: v(n.saturating_sub(1) * nb),
            sinv: v(n.saturating_sub(1) * nx * nx),
            ls: v(tri(nx)),
            ds: v(nx),
            lm: v(n * tri(nu)),
            dm: v(n * nu),
            wdu: v(nu),
            sinvu: v(n * nx * nx),
            lo: v(n * nb),
            hi: v(n * nb),
            mu: v(ngroups),
            xbar0: v(nb),
            cur: v(SLOTS * n * nb),
            prev: v(SLOTS * n * nb),
            hat: v(2 * SLOTS * nb),
            xbar: v(n * nb),
            du: v(n * nu),
            t1: v(nb),
            t2: v(nb),
            t3: v(nb),
            cone_row: vec![false; nb],
            mat: v(nb * nb),
            pa: Pattern::default(),
            pat: Pattern::default(),
            pb: Pattern::default(),
            pbt: Pattern::default(),
            pminv: Pattern::default(),
            phinv: Pattern::default(),
            psinv: Pattern::default(),
            psinvu: Pattern::default(),
            ap: Vec::new(),
            atp: Vec::new(),
            bp: Vec::new(),
            btp: Vec::new(),
            minvp: Vec::new(),
            hinvp: Vec::new(),
            sinvp: Vec::new(),
            sinvup: Vec::new(),
            fin: (0..LANES).map(|_| None).collect(),
            recycle: (0..LANES).map(|_| EnvSolution::default()).collect(),
        }
    }

    /// Loads lane data (scaled), returns which lanes hold a finite problem.
    fn load(
        &mut self,
        settings: &PiMpcSettings,
        groups: &[usize],
        probs: &[&MpcProblem],
    ) -> [bool; LANES] {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        let mut ok = [false; LANES];
        let inf = T::from_f64(f64::INFINITY);
        let (mut s, mut ratio_a, mut ratio_b) = (Vec::new(), Vec::new(), Vec::new());
        for l in 0..LANES {
            let p = probs.get(l).copied().filter(|p| p.is_finite());
            ok[l] = p.is_some();
            // scaling
            s.clear();
            s.resize(nb, 1.0f64);
            if let (Some(p), true) = (p, settings.precondition) {
                let w = &p.weights;
                for i in 0..nx {
                    let q = w.q_diag.get(i).copied().unwrap_or(0.0);
                    let qf = w.qf_diag.get(i).copied().unwrap_or(0.0);
                    let wt = if q > 0.0 {
                        q
                    } else if qf > 0.0 {
                        qf
                    } else {
                        1.0
                    };
                    s[i] = 1.0 / wt.sqrt();
                }
                for j in 0..nu {
                    let r = w.r_diag.get(j).copied().unwrap_or(0.0);
                    let rr = w.r_rate_diag.get(j).copied().unwrap_or(1.0);
                    let wt = if r > 0.0 { r } else { rr };
                    s[nx + j] = settings.input_scale / wt.sqrt();
                }
                // a cone triple shares one scale so the cone keeps its shape
                for &g in groups {
                    let idx = [nx + g, nx + g + 1, nx + g + 2];
                    let mean_w: f64 = idx.iter().map(|&i| 1.0 / (s[i] * s[i])).sum::<f64>() / 3.0;
                    for i in idx {
                        s[i] = 1.0 / mean_w.sqrt();
                    }
                }
            }
            for i in 0..nb {
                self.sx[i][l] = T::from_f64(s[i]);
            }
            let (sxs, sus) = s.split_at(nx);
            // the scaled entries are A_ic·(s_c/s_i) and B_ij·(s_j/s_i): one division per
            // entry of these tables instead of one per entry and stage (the divisions were
            // most of the load's time)
            ratio_a.clear();
            ratio_a.extend((0..nx * nx).map(|ic| sxs[ic % nx] / sxs[ic / nx]));
            ratio_b.clear();
            ratio_b.extend((0..nx * nu).map(|ij| sus[ij % nu] / sxs[ij / nu]));
            for k in 0..n {
                let (ak, bk, ek): (&[f64], &[f64], &[f64]) = match p {
                    Some(p) => (
                        p.a_k(k),
                        p.b.get(k).map(Vec::as_slice).unwrap_or(&[]),
                        p.e_k(k),
                    ),
                    None => (&[], &[], &[]),
                };
                let entry = |m: &[f64], idx: usize| m.get(idx).copied().unwrap_or(0.0);
                for (idx, r) in ratio_a.iter().enumerate() {
                    self.a[k * nx * nx + idx][l] = T::from_f64(entry(ak, idx) * r);
                }
                for (idx, r) in ratio_b.iter().enumerate() {
                    self.b[k * nx * nu + idx][l] = T::from_f64(entry(bk, idx) * r);
                }
                for (i, si) in sxs.iter().enumerate() {
                    self.e[k * nx + i][l] = T::from_f64(entry(ek, i) / si);
                }
                // cost of x̄_{k+1} = [x_{k+1}; u_k]
                for i in 0..nx {
                    let (wq, r) = match p {
                        Some(p) => {
                            let wv = if k + 1 == n {
                                &p.weights.qf_diag
                            } else {
                                &p.weights.q_diag
                            };
                            (
                                wv.get(i).copied().unwrap_or(0.0),
                                p.x_ref
                                    .get(k)
                                    .and_then(|r| r.get(i))
                                    .copied()
                                    .unwrap_or(0.0),
                            )
                        }
                        None => (1.0, 0.0),
                    };
                    self.qdiag[k * nb + i][l] = T::from_f64(wq * sxs[i] * sxs[i]);
                    self.qlin[k * nb + i][l] = T::from_f64(wq * sxs[i] * r);
                }
                for j in 0..nu {
                    let (wr, r) = match p {
                        Some(p) => (
                            p.weights.r_diag.get(j).copied().unwrap_or(0.0),
                            p.u_ref
                                .get(k)
                                .and_then(|r| r.get(j))
                                .copied()
                                .unwrap_or(0.0),
                        ),
                        None => (1.0, 0.0),
                    };
                    self.qdiag[k * nb + nx + j][l] = T::from_f64(wr * sus[j] * sus[j]);
                    self.qlin[k * nb + nx + j][l] = T::from_f64(wr * sus[j] * r);
                }
                // bounds of z_{k+1}
                for i in 0..nb {
                    let (lo, hi) = match p {
                        Some(p) if i < nx => (
                            p.x_min
                                .get(k)
                                .and_then(|v| v.get(i))
                                .copied()
                                .unwrap_or(f64::NEG_INFINITY),
                            p.x_max
                                .get(k)
                                .and_then(|v| v.get(i))
                                .copied()
                                .unwrap_or(f64::INFINITY),
                        ),
                        Some(p) => (
                            p.u_min
                                .get(k)
                                .and_then(|v| v.get(i - nx))
                                .copied()
                                .unwrap_or(f64::NEG_INFINITY),
                            p.u_max
                                .get(k)
                                .and_then(|v| v.get(i - nx))
                                .copied()
                                .unwrap_or(f64::INFINITY),
                        ),
                        None => (f64::NEG_INFINITY, f64::INFINITY),
                    };
                    self.lo[k * nb + i][l] = if lo <= -crate::problem::NO_BOUND {
                        -inf
                    } else {
                        T::from_f64(lo / s[i])
                    };
                    self.hi[k * nb + i][l] = if hi >= crate::problem::NO_BOUND {
                        inf
                    } else {
                        T::from_f64(hi / s[i])
                    };
                }
            }
            for j in 0..nu {
                let w = p
                    .map(|p| p.weights.r_rate_diag.get(j).copied().unwrap_or(1.0))
                    .unwrap_or(1.0);
                self.wrate[j][l] = T::from_f64(w * sus[j] * sus[j]);
            }
            for i in 0..nb {
                let v = match p {
                    Some(p) if i < nx => p.x0.get(i).copied().unwrap_or(0.0),
                    Some(p) => p.u_prev.get(i - nx).copied().unwrap_or(0.0),
                    None => 0.0,
                };
                self.xbar0[i][l] = T::from_f64(v / s[i]);
            }
            for (gi, m) in self.mu.iter_mut().enumerate() {
                let v = p
                    .and_then(|p| p.cones.as_ref())
                    .and_then(|c| c.groups.get(gi))
                    .map(|g| g.mu)
                    .unwrap_or(0.0);
                m[l] = T::from_f64(v);
            }
        }
        ok
    }

    /// Per-stage factors (see `factor_impl`), with AVX2 where available.
    fn factor(&mut self, rho: &Lane<T>) {
        #[cfg(target_arch = "x86_64")]
        if self.fma {
            #[allow(unsafe_code)]
            // SAFETY: `self.fma` is true only if AVX2 and FMA were detected at run time.
            unsafe {
                factor_avx2(self, rho)
            };
            return;
        }
        self.factor_impl(rho);
    }

    /// Per-stage factors: Cholesky of Q̄_k + ρI + ρĀ_kᵀĀ_k (k = 1…N−1; or the low-rank form's,
    /// [`Self::factor_low_rank`]), the terminal diagonal (Q̄_N + ρI)⁻¹, and Cholesky of
    /// W_Δu + ρ(B_kᵀB_k + I) (k = 0…N−1; or the low-rank form's, [`Self::factor_input_low_rank`]).
    #[inline(always)]
    fn factor_impl(&mut self, rho: &Lane<T>) {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        let zero = [T::ZERO; LANES];
        // the Gram matrices below read the columns of A_k, B_k as the rows of Aᵀ_k, Bᵀ_k
        self.transpose_ab();
        // input factors
        for k in 0..if self.low_rank_u { 0 } else { n } {
            let btk = &self.bt[k * nu * nx..(k + 1) * nu * nx];
            let m = &mut self.mat[..nu * nu];
            // symmetric: the lower triangle, mirrored (x·y = y·x exactly, same summation order)
            for i in 0..nu {
                for j in 0..=i {
                    let mut s = zero;
                    for (x, y) in btk[i * nx..(i + 1) * nx]
                        .iter()
                        .zip(&btk[j * nx..(j + 1) * nx])
                    {
                        for l in 0..LANES {
                            s[l] += x[l] * y[l];
                        }
                    }
                    for l in 0..LANES {
                        s[l] = rho[l] * s[l];
                        if i == j {
                            s[l] += rho[l] + self.wrate[i][l];
                        }
                    }
                    m[i * nu + j] = s;
                    m[j * nu + i] = s;
                }
            }
            chol_factor(
                &self.mat[..nu * nu],
                nu,
                &mut self.lm[k * tri(nu)..(k + 1) * tri(nu)],
                &mut self.dm[k * nu..(k + 1) * nu],
            );
        }
        if self.low_rank_u {
            self.factor_input_low_rank(rho);
        }
        if self.low_rank {
            self.factor_low_rank(rho);
        }
        // state factors, stage k = s + 1 uses Ā_k (data index k) and the cost of x̄_k (index s)
        for s in 0..if self.low_rank {
            0
        } else {
            n.saturating_sub(1)
        } {
            let k = s + 1;
            let atk = &self.at[k * nx * nx..(k + 1) * nx * nx];
            let btk = &self.bt[k * nu * nx..(k + 1) * nu * nx];
            // column c of Ā: c < nx → [A[:,c]; 0], else [B[:,c-nx]; e_{c-nx}] (its first nx
            // rows: row c of Aᵀ or row c − nx of Bᵀ)
            let col = |c: usize| -> &[Lane<T>] {
                if c < nx {
                    &atk[c * nx..(c + 1) * nx]
                } else {
                    &btk[(c - nx) * nx..(c - nx + 1) * nx]
                }
            };
            let m = &mut self.mat[..nb * nb];
            for i in 0..nb {
                for j in 0..=i {
                    let mut acc = zero;
                    for (x, y) in col(i).iter().zip(col(j)) {
                        for l in 0..LANES {
                            acc[l] += x[l] * y[l];
                        }
                    }
                    for l in 0..LANES {
                        acc[l] = rho[l] * acc[l];
                        if i == j {
                            let extra = if i >= nx { rho[l] } else { T::ZERO };
                            acc[l] += extra + rho[l] + self.qdiag[s * nb + i][l];
                        }
                    }
                    m[i * nb + j] = acc;
                    m[j * nb + i] = acc;
                }
            }
            chol_factor(
                &self.mat[..nb * nb],
                nb,
                &mut self.lh[s * tri(nb)..(s + 1) * tri(nb)],
                &mut self.dh[s * nb..(s + 1) * nb],
            );
        }
        for i in 0..nb {
            for l in 0..LANES {
                self.hn[i][l] = T::ONE / (self.qdiag[(n - 1) * nb + i][l] + rho[l]);
            }
        }
        // dense inverses from the factors (one solve per unit vector; symmetric)
        for k in 0..if self.low_rank_u { 0 } else { n } {
            dense_inverse(
                &self.lm[k * tri(nu)..(k + 1) * tri(nu)],
                &self.dm[k * nu..(k + 1) * nu],
                &mut self.minv[k * nu * nu..(k + 1) * nu * nu],
                &mut self.t1[..nu],
            );
            // the Δu step multiplies by ρM⁻¹: store it so
            for m in self.minv[k * nu * nu..(k + 1) * nu * nu].iter_mut() {
                let mi = *m;
                *m = lanes(|l| rho[l] * mi[l]);
            }
        }
        for s in 0..if self.low_rank {
            0
        } else {
            n.saturating_sub(1)
        } {
            dense_inverse(
                &self.lh[s * tri(nb)..(s + 1) * tri(nb)],
                &self.dh[s * nb..(s + 1) * nb],
                &mut self.hinv[s * nb * nb..(s + 1) * nb * nb],
                &mut self.t1[..nb],
            );
        }
    }

    /// The low-rank x̄ step's factors (k = s + 1 = 1…N−1): D_k⁻¹ with
    /// D_k = Q̄_k + ρI + ρ·diag(0, I), and the dense −S_k⁻¹ of S_k = ρ⁻¹I + G_k D_k⁻¹ G_kᵀ,
    /// G_k = [A_k B_k] (Cholesky, then one solve per unit vector).
    #[inline(always)]
    fn factor_low_rank(&mut self, rho: &Lane<T>) {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        let zero = [T::ZERO; LANES];
        for s in 0..n.saturating_sub(1) {
            let k = s + 1;
            let wd = &mut self.wd[s * nb..(s + 1) * nb];
            for (i, w) in wd.iter_mut().enumerate() {
                let q = self.qdiag[s * nb + i];
                *w = lanes(|l| {
                    let extra = if i >= nx { rho[l] } else { T::ZERO };
                    T::ONE / (q[l] + rho[l] + extra)
                });
            }
            let ak = &self.a[k * nx * nx..(k + 1) * nx * nx];
            let bk = &self.b[k * nx * nu..(k + 1) * nx * nu];
            let (wx, wu) = wd.split_at(nx);
            let m = &mut self.mat[..nx * nx];
            // symmetric: the lower triangle, mirrored
            for i in 0..nx {
                for j in 0..=i {
                    let mut acc = zero;
                    let (ai, aj) = (&ak[i * nx..(i + 1) * nx], &ak[j * nx..(j + 1) * nx]);
                    for ((x, y), w) in ai.iter().zip(aj).zip(wx) {
                        for l in 0..LANES {
                            acc[l] += x[l] * y[l] * w[l];
                        }
                    }
                    let (bi, bj) = (&bk[i * nu..(i + 1) * nu], &bk[j * nu..(j + 1) * nu]);
                    for ((x, y), w) in bi.iter().zip(bj).zip(wu) {
                        for l in 0..LANES {
                            acc[l] += x[l] * y[l] * w[l];
                        }
                    }
                    if i == j {
                        for l in 0..LANES {
                            acc[l] += T::ONE / rho[l];
                        }
                    }
                    m[i * nx + j] = acc;
                    m[j * nx + i] = acc;
                }
            }
            neg_spd_inverse(
                &self.mat[..nx * nx],
                (&mut self.ls, &mut self.ds),
                &mut self.sinv[s * nx * nx..(s + 1) * nx * nx],
                &mut self.t1[..nx],
            );
        }
    }

    /// The low-rank Δu step's factors (k = 0…N−1): ŵ = ρD_u⁻¹ with D_u = W_Δu + ρI, and the
    /// dense −(ρS_k)⁻¹ of ρS_k = I + B_k diag(ŵ) B_kᵀ (Cholesky, then one solve per unit
    /// vector). ρS_k = I + (a positive semidefinite matrix), so its factor cannot break down.
    #[inline(always)]
    fn factor_input_low_rank(&mut self, rho: &Lane<T>) {
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.n);
        let zero = [T::ZERO; LANES];
        for (w, r) in self.wdu.iter_mut().zip(&self.wrate) {
            let r = *r;
            *w = lanes(|l| rho[l] / (r[l] + rho[l]));
        }
        for k in 0..n {
            let bk = &self.b[k * nx * nu..(k + 1) * nx * nu];
            let m = &mut self.mat[..nx * nx];
            // symmetric: the lower triangle, mirrored
            for i in 0..nx {
                for j in 0..=i {
                    let mut acc = zero;
                    let (bi, bj) = (&bk[i * nu..(i + 1) * nu], &bk[j * nu..(j + 1) * nu]);
                    for ((x, y), w) in bi.iter().zip(bj).zip(&self.wdu) {
                        for l in 0..LANES {
                            acc[l] += x[l] * y[l] * w[l];
                        }
                    }
                    if i == j {
                        for l in 0..LANES {
                            acc[l] += T::ONE;
                        }
                    }
                    m[i * nx + j] = acc;
                    m[j * nx + i] = acc;
                }
            }
            neg_spd_inverse(
                &self.mat[..nx * nx],
                (&mut self.ls, &mut self.ds),
                &mut self.sinvu[k * nx * nx..(k + 1) * nx * nx],
                &mut self.t1[..nx],
            );
        }
    }

    /// Aᵀ_k and Bᵀ_k from A_k, B_k (row-major), so the factor's Gram matrices and every
    /// product in the iteration read contiguous rows.
    #[inline(always)]
    fn transpose_ab(&mut self) {
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.n);
        for k in 0..n {
            for i in 0..nx {
                for c in 0..nx {
                    self.at[(k * nx + c) * nx + i] = self.a[(k * nx + i) * nx + c];
                }
                for j in 0..nu {
                    self.bt[(k * nu + j) * nx + i] = self.b[(k * nx + i) * nu + j];
                }
            }
        }
    }

    /// One ADMM iteration from the extrapolated point cur + coef ∘ (cur − prev) into `prev`
    /// (which then holds the new iterate) with the per-lane penalty `rho` and over-relaxation
    /// `relax` (`None` = α = 1); returns the per-lane sums of the squared iterate changes
    /// (see [`Sums`]; `prim` and `dual` only with `split`, which adaptive ρ needs, else zero).
    fn iterate(
        &mut self,
        rho: &Lane<T>,
        coef: &Lane<T>,
        relax: Option<T>,
        split: bool,
        groups: &[usize],
        cone_kind: Option<ConeKind>,
    ) -> Sums<T> {
        #[cfg(target_arch = "x86_64")]
        if self.fma {
            #[allow(unsafe_code)]
            // SAFETY: `self.fma` is true only if AVX2 and FMA were detected at run time.
            return unsafe {
                if split {
                    iterate_avx2_fma::<T, true>(self, rho, coef, relax, groups, cone_kind)
                } else {
                    iterate_avx2_fma::<T, false>(self, rho, coef, relax, groups, cone_kind)
                }
            };
        }
        if split {
            self.iterate_impl::<Plain, true>(rho, coef, relax, groups, cone_kind)
        } else {
            self.iterate_impl::<Plain, false>(rho, coef, relax, groups, cone_kind)
        }
    }

    #[inline(always)]
    fn iterate_impl<M: Madd, const SPLIT: bool>(
        &mut self,
        rho: &Lane<T>,
        coef: &Lane<T>,
        relax: Option<T>,
        groups: &[usize],
        cone_kind: Option<ConeKind>,
    ) -> Sums<T> {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        let zero = [T::ZERO; LANES];
        let rho = *rho;
        let third = T::ONE / T::from_f64(3.0);
        let half = T::from_f64(0.5);
        let two = T::from_f64(2.0);
        let slot_len = n * nb;
        let ring_len = SLOTS * nb;
        let mut res = zero;
        let mut prim = zero;
        let mut dual = zero;
        let one_minus = relax.map(|al| (al, T::ONE - al));
        for f in self.cone_row.iter_mut() {
            *f = false;
        }
        if cone_kind.is_some() {
            for (gi, &g) in groups.iter().enumerate() {
                if self.mu.get(gi).is_some() {
                    for r in nx + g..nx + g + 3 {
                        if let Some(f) = self.cone_row.get_mut(r) {
                            *f = true;
                        }
                    }
                }
            }
        }
        fill_hat(
            &mut self.hat[..ring_len],
            &self.cur,
            &self.prev,
            coef,
            0,
            slot_len,
            nb,
        );
        // One sweep over the stages. Stage s needs the extrapolated iterate of stages s and
        // s + 1 (a two-stage ring filled just before its first use) and writes its new
        // iterate into `prev` at stage s, which the ring no longer needs.
        for s in 0..n {
            let k = s + 1;
            let (r0, r1) = self.hat.split_at_mut(ring_len);
            let (h0, h1) = if s % 2 == 0 {
                (&*r0, &mut r1[..ring_len])
            } else {
                (&*r1, &mut r0[..ring_len])
            };
            if k < n {
                fill_hat(h1, &self.cur, &self.prev, coef, k, slot_len, nb);
            }
            let h1 = &*h1;
            let hs = |slot: usize| slot * nb..(slot + 1) * nb;
            // block 1a: Δu_s = (ρM_s⁻¹) B̄_sᵀ (v̂_s − β̂_s) (ρ folded into the stored inverse)
            if self.low_rank_u {
                // w = v̂ − β̂ = (w_x, w_u); Woodbury with B D_u⁻¹Bᵀ = S − ρ⁻¹I folds the Bᵀw_x
                // term: Δu = ŵ ∘ (w_u − B_sᵀ(ρS_s)⁻¹(B_s(ŵ ∘ w_u) − w_x)), ŵ = ρD_u⁻¹
                let (v, be) = (&h0[hs(SLOT_V)], &h0[hs(SLOT_BE)]);
                let (vx, vu) = v.split_at(nx);
                let (bx, bu) = be.split_at(nx);
                let g = &mut self.t1[..nx];
                for ((gi, vi), bi) in g.iter_mut().zip(vx).zip(bx) {
                    let (vi, bi) = (*vi, *bi);
                    *gi = lanes(|l| bi[l] - vi[l]);
                }
                let t = &mut self.t2[..nu];
                let du = &mut self.du[s * nu..(s + 1) * nu];
                for (((ti, d), vi), (bi, w)) in t
                    .iter_mut()
                    .zip(du.iter_mut())
                    .zip(vu)
                    .zip(bu.iter().zip(&self.wdu))
                {
                    let (vi, bi, w) = (*vi, *bi, *w);
                    *ti = lanes(|l| vi[l] - bi[l]);
                    let tv = *ti;
                    *d = lanes(|l| w[l] * tv[l]);
                }
                // t1 = B_s(ŵ ∘ w_u) − w_x, t3 = −(ρS_s)⁻¹ t1, t2 = w_u + B_sᵀ t3
                M::mat_acc::<T>(g, &self.pb, &self.bp, &self.b, s, du);
                let y = &mut self.t3[..nx];
                for x in y.iter_mut() {
                    *x = zero;
                }
                M::mat_acc::<T>(
                    y,
                    &self.psinvu,
                    &self.sinvup,
                    &self.sinvu,
                    s,
                    &self.t1[..nx],
                );
                M::mat_acc::<T>(t, &self.pbt, &self.btp, &self.bt, s, &self.t3[..nx]);
                for ((d, ti), w) in du.iter_mut().zip(t.iter()).zip(&self.wdu) {
                    let (tv, w) = (*ti, *w);
                    *d = lanes(|l| w[l] * tv[l]);
                }
            } else {
                // w = v̂ − β̂: its state rows into t1, its input rows straight into t2 (no
                // small copies: each is a libc memcpy call)
                let w = &mut self.t1[..nx];
                let t = &mut self.t2[..nu];
                let (v, be) = (&h0[hs(SLOT_V)], &h0[hs(SLOT_BE)]);
                for ((wi, vi), bi) in w.iter_mut().chain(t.iter_mut()).zip(v).zip(be) {
                    let (vi, bi) = (*vi, *bi);
                    *wi = lanes(|l| vi[l] - bi[l]);
                }
                M::mat_acc::<T>(t, &self.pbt, &self.btp, &self.bt, s, w);
                let du = &mut self.du[s * nu..(s + 1) * nu];
                for d in du.iter_mut() {
                    *d = zero;
                }
                M::mat_acc::<T>(du, &self.pminv, &self.minvp, &self.minv, s, t);
            }
            // block 1b: x̄_k = H_k [q̄_k + ρ(ẑ_k − θ̂_k) + ρĀ_kᵀ(ẑ_{k+1} − v̂_k + λ̂_k − ē_k)]
            {
                let (z, th) = (&h0[hs(SLOT_Z)], &h0[hs(SLOT_TH)]);
                let q = &self.qlin[s * nb..(s + 1) * nb];
                if k < n && self.low_rank {
                    // x̄ = H r with r = r₀ + ρG_kᵀw, w = (ẑ_{k+1} − v̂_k + λ̂_k − ē_k)'s state
                    // rows (λ̂ = −β̂) and r₀ the rest of the right-hand side (the input rows of
                    // Ā_kᵀ's identity block included). Woodbury with G D⁻¹Gᵀ = S − ρ⁻¹I folds
                    // the Gᵀw term: x̄ = D⁻¹(r₀ − G_kᵀ S⁻¹(G_k D⁻¹r₀ − w)).
                    let (z1, v, be) = (&h1[hs(SLOT_Z)], &h1[hs(SLOT_V)], &h1[hs(SLOT_BE)]);
                    let e = &self.e[k * nx..(k + 1) * nx];
                    let mw = &mut self.t1[..nx];
                    for ((((o, zi), vi), bi), ei) in mw.iter_mut().zip(z1).zip(v).zip(be).zip(e) {
                        let (zi, vi, bi, ei) = (*zi, *vi, *bi, *ei);
                        *o = lanes(|l| vi[l] + bi[l] + ei[l] - zi[l]);
                    }
                    state_rhs(&mut self.t2[..nb], nx, q, (z, th), (z1, v, be), &rho);
                    let wd = &self.wd[s * nb..(s + 1) * nb];
                    let xb = &mut self.xbar[s * nb..(s + 1) * nb];
                    for ((x, r), w) in xb.iter_mut().zip(&self.t2[..nb]).zip(wd) {
                        let (r, w) = (*r, *w);
                        *x = lanes(|l| r[l] * w[l]);
                    }
                    // t1 = G_k D⁻¹r₀ − w, then t3 = −S⁻¹ t1, then t2 = r₀ + G_kᵀ t3
                    let mw = &mut self.t1[..nx];
                    M::mat_acc::<T>(mw, &self.pa, &self.ap, &self.a, k, &xb[..nx]);
                    M::mat_acc::<T>(mw, &self.pb, &self.bp, &self.b, k, &xb[nx..nb]);
                    let sv = &mut self.t3[..nx];
                    for x in sv.iter_mut() {
                        *x = zero;
                    }
                    M::mat_acc::<T>(sv, &self.psinv, &self.sinvp, &self.sinv, s, &self.t1[..nx]);
                    let (rx, ru) = self.t2[..nb].split_at_mut(nx);
                    let sv = &self.t3[..nx];
                    M::mat_acc::<T>(rx, &self.pat, &self.atp, &self.at, k, sv);
                    M::mat_acc::<T>(ru, &self.pbt, &self.btp, &self.bt, k, sv);
                    for ((x, r), w) in xb.iter_mut().zip(&self.t2[..nb]).zip(wd) {
                        let (r, w) = (*r, *w);
                        *x = lanes(|l| r[l] * w[l]);
                    }
                } else if k < n {
                    // λ̂ = −β̂ (see the update of block 2); y = ρ(ẑ_{k+1} − v̂_k − β̂_k − ē_k):
                    // its state rows go through Āᵀ (into t1), its input rows (Āᵀ's identity
                    // block) are added to the right-hand side where it is built (in t2)
                    let (z1, v, be) = (&h1[hs(SLOT_Z)], &h1[hs(SLOT_V)], &h1[hs(SLOT_BE)]);
                    let e = &self.e[k * nx..(k + 1) * nx];
                    let yx = &mut self.t1[..nx];
                    for ((((yi, zi), vi), bi), ei) in yx.iter_mut().zip(z1).zip(v).zip(be).zip(e) {
                        let (zi, vi, bi, ei) = (*zi, *vi, *bi, *ei);
                        *yi = lanes(|l| rho[l] * (zi[l] - vi[l] - bi[l] - ei[l]));
                    }
                    state_rhs(&mut self.t2[..nb], nx, q, (z, th), (z1, v, be), &rho);
                    let (rx, ru) = self.t2[..nb].split_at_mut(nx);
                    let yx = &self.t1[..nx];
                    M::mat_acc::<T>(rx, &self.pat, &self.atp, &self.at, k, yx);
                    M::mat_acc::<T>(ru, &self.pbt, &self.btp, &self.bt, k, yx);
                    let xb = &mut self.xbar[s * nb..(s + 1) * nb];
                    for x in xb.iter_mut() {
                        *x = zero;
                    }
                    M::mat_acc::<T>(xb, &self.phinv, &self.hinvp, &self.hinv, s, &self.t2[..nb]);
                } else {
                    // terminal stage: H_N is diagonal; the right-hand side is built in x̄
                    let xb = &mut self.xbar[s * nb..(s + 1) * nb];
                    for ((((o, qi), zi), ti), h) in
                        xb.iter_mut().zip(q).zip(z).zip(th).zip(&self.hn)
                    {
                        let (qi, zi, ti, hi) = (*qi, *zi, *ti, *h);
                        *o = lanes(|l| (qi[l] + rho[l] * (zi[l] - ti[l])) * hi[l]);
                    }
                }
            }
            // block 2 (z, v), duals, residual, one pass over the rows. The matrix parts of
            // c = Ā_s x̄_s + ē_s − λ̂_s (λ̂ = −β̂) and b = B̄_s Δu_s + β̂_s: state rows into
            // t1 and t2; their input rows are x̄_s's and Δu_s's own, read where they are.
            let st = s * nb..(s + 1) * nb;
            let xs: &[Lane<T>] = if s == 0 {
                &self.xbar0
            } else {
                &self.xbar[(s - 1) * nb..s * nb]
            };
            let cm = &mut self.t1[..nx];
            cm.copy_from_slice(&self.e[s * nx..(s + 1) * nx]);
            M::mat_acc::<T>(cm, &self.pa, &self.ap, &self.a, s, &xs[..nx]);
            M::mat_acc::<T>(cm, &self.pb, &self.bp, &self.b, s, &xs[nx..nb]);
            let du = &self.du[s * nu..(s + 1) * nu];
            let bm = &mut self.t2[..nx];
            for b in bm.iter_mut() {
                *b = zero;
            }
            M::mat_acc::<T>(bm, &self.pb, &self.bp, &self.b, s, du);
            let (hz, hv, hth, hbe) = (
                &h0[hs(SLOT_Z)],
                &h0[hs(SLOT_V)],
                &h0[hs(SLOT_TH)],
                &h0[hs(SLOT_BE)],
            );
            let xb = &self.xbar[st.clone()];
            let (lo, hi) = (&self.lo[st.clone()], &self.hi[st.clone()]);
            let (oz_all, rest) = self.prev.split_at_mut(slot_len);
            let (ov_all, rest) = rest.split_at_mut(slot_len);
            let (oth_all, obe_all) = rest.split_at_mut(slot_len);
            let out = Rows {
                z: &mut oz_all[st.clone()],
                v: &mut ov_all[st.clone()],
                th: &mut oth_all[st.clone()],
                be: &mut obe_all[st.clone()],
            };
            let mut sums = Sums {
                total: res,
                prim,
                dual,
            };
            let hat = HatRows {
                z: hz,
                v: hv,
                th: hth,
                be: hbe,
            };
            // cone rows are finished after their group is projected: their a, b, c wait in
            // the input rows of t1, t2, t3 (state rows of t1, t2 hold cm, bm; cones are on
            // inputs, so the two never overlap)
            let cone_row = &self.cone_row[..nb];
            let (t1, rest) = (&mut self.t1[..nb], &mut self.t2[..nb]);
            let (cm, stash_c) = t1.split_at_mut(nx);
            let (bm, stash_b) = rest.split_at_mut(nx);
            let stash_a = &mut self.t3[..nb];
            let (out_z, out_v, out_th, out_be) = (out.z, out.v, out.th, out.be);
            for i in 0..nb {
                let (cmi, bmi) = if i < nx {
                    (cm[i], bm[i])
                } else {
                    (xs[i], du[i - nx])
                };
                let (a, b, c) = abc(xb[i], cmi, bmi, &hat, i, one_minus);
                if cone_row[i] {
                    stash_a[i] = a;
                    stash_b[i - nx] = b;
                    stash_c[i - nx] = c;
                    continue;
                }
                let (lw, hg) = (lo[i], hi[i]);
                let z = lanes(|l| {
                    let p = (two * a[l] + b[l] + c[l]) * third;
                    p.max(lw[l]).min(hg[l])
                });
                finish_row::<T, SPLIT>(
                    i,
                    z,
                    (a, b, c),
                    &hat,
                    (&mut *out_z, &mut *out_v, &mut *out_th, &mut *out_be),
                    &mut sums,
                    half,
                );
            }
            if let Some(kind) = cone_kind {
                for (gi, &g) in groups.iter().enumerate() {
                    let rows = [nx + g, nx + g + 1, nx + g + 2];
                    let Some(mu) = self.mu.get(gi) else { continue };
                    let get = |i: usize| (stash_a[i], stash_b[i - nx], stash_c[i - nx]);
                    let abc3 = rows.map(get);
                    let p = |r: usize, l: usize| {
                        let (a, b, c) = abc3[r];
                        (two * a[l] + b[l] + c[l]) * third
                    };
                    let mut z3 = [zero; 3];
                    let iz = rows[2];
                    for l in 0..LANES {
                        let tlo = lo[iz][l].max(T::ZERO);
                        let (fx, fy, fz) =
                            project_cone(kind, p(0, l), p(1, l), p(2, l), mu[l], tlo, hi[iz][l]);
                        z3[0][l] = fx;
                        z3[1][l] = fy;
                        z3[2][l] = fz;
                    }
                    for r in 0..3 {
                        finish_row::<T, SPLIT>(
                            rows[r],
                            z3[r],
                            abc3[r],
                            &hat,
                            (&mut *out_z, &mut *out_v, &mut *out_th, &mut *out_be),
                            &mut sums,
                            half,
                        );
                    }
                }
            }
            res = sums.total;
            prim = sums.prim;
            dual = sums.dual;
        }
        Sums {
            total: res,
            prim,
            dual,
        }
    }

    /// Writes lane `l` of the current iterate as an unscaled solution: u from the copy z; x
    /// from z, or (with `rollout`) the f64 rollout of the dynamics of `prob` under those u.
    /// Zeros are written as +0 (the sign of a zero may depend on the block's other lanes).
    fn extract(&self, l: usize, sol: &mut EnvSolution, prob: Option<&MpcProblem>, rollout: bool) {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        sol.u.resize(n, Vec::new());
        sol.x.resize(n, Vec::new());
        for s in 0..n {
            let z = &self.cur[s * nb..(s + 1) * nb];
            if let Some(x) = sol.x.get_mut(s) {
                x.clear();
                x.extend((0..nx).map(|i| (z[i][l] * self.sx[i][l]).to_f64() + 0.0));
            }
            if let Some(u) = sol.u.get_mut(s) {
                u.clear();
                u.extend((nx..nb).map(|i| (z[i][l] * self.sx[i][l]).to_f64() + 0.0));
            }
        }
        if let (true, Some(p)) = (rollout, prob) {
            // x_{s+1} = A_s x_s + B_s u_s + e_s, summed in that order (validated problems:
            // every row is complete)
            let mut xk: Vec<f64> = p.x0.clone();
            let mut next = vec![0.0; nx];
            for s in 0..n {
                let (a, e) = (p.a_k(s), p.e_k(s));
                let b = p.b.get(s).map(Vec::as_slice).unwrap_or(&[]);
                let u = sol.u.get(s).map(Vec::as_slice).unwrap_or(&[]);
                for (i, o) in next.iter_mut().enumerate() {
                    let mut acc = e.get(i).copied().unwrap_or(0.0);
                    let a_row = a.get(i * nx..(i + 1) * nx).unwrap_or(&[]);
                    for (aic, xc) in a_row.iter().zip(&xk) {
                        acc += aic * xc;
                    }
                    let b_row = b.get(i * nu..(i + 1) * nu).unwrap_or(&[]);
                    for (bij, uj) in b_row.iter().zip(u) {
                        acc += bij * uj;
                    }
                    *o = acc + 0.0;
                }
                if let Some(x) = sol.x.get_mut(s) {
                    x.clone_from(&next);
                }
                std::mem::swap(&mut xk, &mut next);
            }
        }
        debug_assert_eq!(sol.u.first().map(Vec::len).unwrap_or(nu), nu);
    }

    /// Loads a block (≤ LANES problems), factors it and detects its sparsity patterns; lanes
    /// with non-finite data are finished at once with a numerical-error status.
    /// `rho` is each lane's penalty (the settings' ρ, or a lane's adapted ρ).
    fn start_block(
        &mut self,
        settings: &PiMpcSettings,
        groups: &[usize],
        probs: &[&MpcProblem],
        rho: Lane<T>,
    ) -> Ctl<T> {
        debug_assert_eq!(groups.len(), self.ngroups);
        let (nx, nu, n) = (self.d.nx, self.d.nu, self.d.n);
        self.low_rank = settings.state_step == StepForm::LowRank;
        self.low_rank_u = settings.input_step == StepForm::LowRank;
        let ok = self.load(settings, groups, probs);
        self.factor(&rho);
        self.pack(settings.sparse_kernels);
        for f in &mut self.fin {
            *f = None;
        }
        let used = probs.len().min(LANES);
        let mut ctl = Ctl {
            used,
            rho,
            alpha: splat(T::ONE),
            r_prev: splat(T::from_f64(f64::INFINITY)),
            coef: splat(T::ZERO),
            it: [0; LANES],
            resid: [f64::NAN; LANES],
            done: [true; LANES],
            ok,
        };
        for l in 0..used {
            ctl.done[l] = !ok[l];
            if !ok[l]
                && let Some(f) = self.fin.get_mut(l)
            {
                *f = Some(Finished {
                    sol: crate::reference::nan_solution(nx, nu, n),
                    y: None,
                    rho: rho[l],
                });
            }
        }
        ctl
    }

    /// Initial iterate from the block's stored warm start (or zero).
    fn init_from_warm(&mut self, warm: &WarmBlock<T>, mode: WarmStart, ctl: &Ctl<T>) {
        let (n, nb) = (self.d.n, self.d.nb());
        let slot_len = n * nb;
        for (dst, src) in self
            .cur
            .chunks_exact_mut(slot_len)
            .zip(warm.y.chunks_exact(slot_len))
        {
            for s in 0..n {
                let from = match mode {
                    WarmStart::Shifted => (s + 1).min(n - 1),
                    _ => s,
                };
                for i in 0..nb {
                    let v = src[from * nb + i];
                    let d = &mut dst[s * nb + i];
                    for l in 0..LANES {
                        d[l] = if mode != WarmStart::Cold && warm.valid[l] && ctl.ok[l] {
                            v[l]
                        } else {
                            T::ZERO
                        };
                    }
                }
            }
        }
        if mode == WarmStart::Shifted {
            for l in 0..LANES {
                if warm.valid[l] && ctl.ok[l] {
                    self.extend_last_stage(l);
                }
            }
        }
        // stored duals are scaled by the lane's ρ at the end of its last solve
        if mode != WarmStart::Cold {
            for l in 0..LANES {
                if warm.valid[l] && ctl.ok[l] && warm.rho[l] > T::ZERO && warm.rho[l] != ctl.rho[l]
                {
                    self.scale_duals(l, warm.rho[l] / ctl.rho[l]);
                }
            }
        }
        // coef = 0 and prev = cur: the first iteration starts from cur itself
        self.prev.copy_from_slice(&self.cur);
    }

    /// The shifted warm start's new last stage for lane `l`: an input u that does to the state
    /// what the stage before's input does, fitted within the last stage's box (see
    /// [`Self::fit_last_input`]), the state propagated through the new problem's last stage,
    /// x_N = A x_{N−1} + B_{N−1} u + e (clipped), and v = B̄Δu consistent with it; the duals
    /// stay repeated. Repeating the old last stage instead puts x_N one stage behind.
    fn extend_last_stage(&mut self, l: usize) {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        if n < 2 {
            return;
        }
        let slot_len = n * nb;
        let (s, p) = (n - 1, n - 2);
        let zp = SLOT_Z * slot_len + p * nb;
        let zs = SLOT_Z * slot_len + s * nb;
        let vs = SLOT_V * slot_len + s * nb;
        let clip = |v: T, i: usize, lo: &[Lane<T>], hi: &[Lane<T>]| {
            v.max(lo[s * nb + i][l]).min(hi[s * nb + i][l])
        };
        let held: Vec<T> = (0..nu).map(|j| self.cur[zp + nx + j][l]).collect();
        let mut u: Vec<T> = held
            .iter()
            .enumerate()
            .map(|(j, &v)| clip(v, nx + j, &self.lo, &self.hi))
            .collect();
        self.fit_last_input(l, &held, &mut u);
        let du: Vec<T> = u.iter().zip(&held).map(|(a, b)| *a - *b).collect();
        for i in 0..nx {
            let mut acc = self.e[s * nx + i][l];
            let mut bdu = T::ZERO;
            for c in 0..nx {
                acc += self.a[(s * nx + i) * nx + c][l] * self.cur[zp + c][l];
            }
            for j in 0..nu {
                let bij = self.b[(s * nx + i) * nu + j][l];
                acc += bij * u[j];
                bdu += bij * du[j];
            }
            self.cur[zs + i][l] = clip(acc, i, &self.lo, &self.hi);
            self.cur[vs + i][l] = bdu;
        }
        for j in 0..nu {
            self.cur[zs + nx + j][l] = u[j];
            self.cur[vs + nx + j][l] = du[j];
        }
    }

    /// The new last stage's input for lane `l` (design decision 20): starting from the held
    /// input clipped to the box (`u` on entry), `LAST_FIT_SWEEPS` sweeps of cyclic coordinate
    /// descent on
    ///
    ///   min ½‖B_{N−1}u − B_{N−2}u_{N−2}‖² + ½γ‖u − u_clip‖²,  lo ≤ u ≤ hi,
    ///
    /// (scaled units; u_{N−2} = `held`, the shifted stage before's input; γ = 10⁻² × the mean
    /// squared column norm of B_{N−1}, which only settles the directions B_{N−1} does not see).
    /// Where the input-to-state map changes at the new stage (in the centroidal model: a gait
    /// switch enters the horizon, the lifting foot's forces are boxed to zero and the landing
    /// foot's columns appear), the held input would leave the new stage's momentum rate short;
    /// the fit moves that effect to the inputs that can carry it. Where B_{N−1} = B_{N−2} and the
    /// held input is inside the box, the start is already the minimiser and nothing moves.
    fn fit_last_input(&self, l: usize, held: &[T], u: &mut [T]) {
        let (nx, nu, n, nb) = (self.d.nx, self.d.nu, self.d.n, self.d.nb());
        let (s, p) = (n - 1, n - 2);
        let bs = |i: usize, j: usize| self.b[(s * nx + i) * nu + j][l];
        let bp = |i: usize, j: usize| self.b[(p * nx + i) * nu + j][l];
        let col_sq: Vec<T> = (0..nu)
            .map(|j| (0..nx).fold(T::ZERO, |acc, i| acc + bs(i, j) * bs(i, j)))
            .collect();
        let mean_sq = col_sq.iter().fold(T::ZERO, |acc, c| acc + *c) / T::from_f64(nu as f64);
        if !(mean_sq > T::ZERO && mean_sq.is_finite()) {
            return;
        }
        let gamma = T::from_f64(1e-2) * mean_sq;
        let start: Vec<T> = u.to_vec();
        // r = B_{N−1}u − B_{N−2}u_{N−2}
        let mut r: Vec<T> = (0..nx)
            .map(|i| (0..nu).fold(T::ZERO, |acc, j| acc + bs(i, j) * u[j] - bp(i, j) * held[j]))
            .collect();
        if !r.iter().all(|v| v.is_finite()) {
            return;
        }
        for _ in 0..LAST_FIT_SWEEPS {
            for j in 0..nu {
                let grad = (0..nx).fold(gamma * (u[j] - start[j]), |acc, i| acc + bs(i, j) * r[i]);
                let next = (u[j] - grad / (col_sq[j] + gamma))
                    .max(self.lo[s * nb + nx + j][l])
                    .min(self.hi[s * nb + nx + j][l]);
                let step = next - u[j];
                if step != T::ZERO {
                    for (i, ri) in r.iter_mut().enumerate() {
                        *ri += bs(i, j) * step;
                    }
                    u[j] = next;
                }
            }
        }
    }

    /// Multiplies lane `l`'s scaled duals θ, β (and so λ = −β) in `cur` by `f` (a ρ change ρ → ρ' scales
    /// them by ρ/ρ').
    fn scale_duals(&mut self, l: usize, f: T) {
        let slot_len = self.d.n * self.d.nb();
        for c in self
            .cur
            .iter_mut()
            .skip(SLOT_TH * slot_len)
            .take((SLOTS - SLOT_TH) * slot_len)
        {
            c[l] *= f;
        }
    }

    /// Residual balancing for lane `l` (see `PiMpcSettings::adaptive_rho`): returns true if its
    /// ρ changed (its duals are rescaled and its acceleration restarted; the block must
    /// refactor before the next iteration).
    fn adapt_rho(
        &mut self,
        l: usize,
        sums: &Sums<T>,
        ctl: &mut Ctl<T>,
        tol: f64,
        (lo, hi): (f64, f64),
    ) -> bool {
        let rho = ctl.rho[l].to_f64();
        // OSQP-style normalisation: the primal residual relative to the copies' size, the
        // dual residual relative to the (unscaled) duals' size
        let slot_len = self.d.n * self.d.nb();
        let sq = |r: std::ops::Range<usize>| -> f64 {
            self.cur.get(r).map_or(0.0, |c| {
                c.iter()
                    .map(|v| v[l].to_f64() * v[l].to_f64())
                    .sum::<f64>()
                    .sqrt()
            })
        };
        let norm_primal = sq(0..SLOT_TH * slot_len).max(1e-12);
        // ‖(θ, β, λ)‖ with λ = −β
        let (nth, nbe) = (
            sq(SLOT_TH * slot_len..SLOT_BE * slot_len),
            sq(SLOT_BE * slot_len..SLOTS * slot_len),
        );
        let norm_dual = (rho * (nth * nth + 2.0 * nbe * nbe).sqrt()).max(1e-12);
        let r_prim = sums.prim[l].to_f64().sqrt() / norm_primal;
        let r_dual = rho * sums.dual[l].to_f64().sqrt() / norm_dual;
        if !(r_prim.is_finite() && r_dual.is_finite() && r_prim > 0.0 && r_dual > 0.0) {
            return false;
        }
        let cand = (rho * (r_prim / r_dual).sqrt()).clamp(lo, hi);
        if cand <= rho * tol && cand >= rho / tol {
            return false;
        }
        let new = T::from_f64(cand);
        self.scale_duals(l, ctl.rho[l] / new);
        for (p, c) in self.prev.iter_mut().zip(&self.cur) {
            p[l] = c[l];
        }
        ctl.coef[l] = T::ZERO;
        ctl.rho[l] = new;
        ctl.alpha[l] = T::ONE;
        ctl.r_prev[l] = T::from_f64(f64::INFINITY);
        true
    }

    /// Initial iterate and acceleration state from saved lanes of an interrupted block.
    fn init_from_states(&mut self, states: &[LaneState<T>], ctl: &mut Ctl<T>) {
        for (c, p) in self.cur.iter_mut().zip(self.prev.iter_mut()) {
            *c = [T::ZERO; LANES];
            *p = [T::ZERO; LANES];
        }
        ctl.coef = splat(T::ZERO);
        for (l, st) in states.iter().enumerate().take(LANES) {
            for ((c, p), (sc, sp)) in self
                .cur
                .iter_mut()
                .zip(self.prev.iter_mut())
                .zip(st.cur.iter().zip(&st.prev))
            {
                c[l] = *sc;
                p[l] = *sp;
            }
            ctl.alpha[l] = st.alpha;
            ctl.r_prev[l] = st.r_prev;
            ctl.coef[l] = st.coef;
            ctl.it[l] = st.it;
            ctl.resid[l] = st.resid;
        }
    }

    /// Saves lane `l` of an interrupted block.
    fn save_lane(&self, l: usize, env: usize, ctl: &Ctl<T>) -> LaneState<T> {
        LaneState {
            env,
            cur: self.cur.iter().map(|c| c[l]).collect(),
            prev: self.prev.iter().map(|p| p[l]).collect(),
            rho: ctl.rho[l],
            alpha: ctl.alpha[l],
            r_prev: ctl.r_prev[l],
            coef: ctl.coef[l],
            it: ctl.it[l],
            resid: ctl.resid[l],
        }
    }

    /// Iterates until every lane has stopped (residual ≤ eps, iteration cap or non-finite
    /// residual), or, with `exit_at > 0`, until at most `exit_at` lanes still run (and at
    /// least one lane stopped in this call). Stopped lanes are written to `self.fin` at the
    /// iteration they stop.
    #[allow(clippy::too_many_arguments)]
    fn run(
        &mut self,
        settings: &PiMpcSettings,
        groups: &[usize],
        cone_kind: Option<ConeKind>,
        probs: &[&MpcProblem],
        ctl: &mut Ctl<T>,
        exit_at: usize,
    ) {
        let (n, nb) = (self.d.n, self.d.nb());
        let rho0 = T::from_f64(settings.rho);
        let eta = T::from_f64(settings.restart_eta);
        let eps = settings.eps;
        let denom = (n * nb) as f64;
        let relax = (settings.relaxation != 1.0).then(|| T::from_f64(settings.relaxation));
        let (rho_lo, rho_hi) = (settings.rho * 1e-4, settings.rho * 1e4);
        let start_active = (0..ctl.used).filter(|&l| !ctl.done[l]).count();
        if start_active == 0 {
            return;
        }
        let exit_at = exit_at.min(start_active - 1);
        loop {
            let sums = self.iterate(
                &ctl.rho,
                &ctl.coef,
                relax,
                settings.adaptive_rho,
                groups,
                cone_kind,
            );
            std::mem::swap(&mut self.cur, &mut self.prev); // cur = new, prev = old
            // the stop residual in the settings' ρ units (independent of a lane's adapted ρ)
            let mut r = sums.total;
            for v in r.iter_mut() {
                *v *= rho0;
            }
            let mut coef = splat(T::ZERO);
            for l in 0..LANES {
                if settings.accelerate && r[l] < eta * ctl.r_prev[l] {
                    let a = ctl.alpha[l].to_f64();
                    let a_next = (1.0 + (1.0 + 4.0 * a * a).sqrt()) / 2.0;
                    coef[l] = T::from_f64((a - 1.0) / a_next);
                    ctl.alpha[l] = T::from_f64(a_next);
                    ctl.r_prev[l] = r[l];
                } else {
                    ctl.alpha[l] = T::ONE;
                    ctl.r_prev[l] = ctl.r_prev[l] / eta;
                }
            }
            // the next iteration extrapolates with it as it sweeps the stages
            ctl.coef = coef;
            let mut active = 0;
            let mut refactor = false;
            for l in 0..ctl.used {
                if ctl.done[l] {
                    continue;
                }
                ctl.it[l] += 1;
                let it = ctl.it[l];
                let rms = (r[l].to_f64() / denom).sqrt();
                ctl.resid[l] = rms;
                let status = if !rms.is_finite() {
                    SolveStatus::NumericalError
                } else if rms <= eps {
                    SolveStatus::Solved
                } else if it >= settings.max_iter {
                    SolveStatus::MaxIterations
                } else {
                    active += 1;
                    if settings.adaptive_rho && it.is_multiple_of(settings.rho_adapt_interval) {
                        refactor |= self.adapt_rho(
                            l,
                            &sums,
                            ctl,
                            settings.rho_adapt_tolerance,
                            (rho_lo, rho_hi),
                        );
                    }
                    continue;
                };
                ctl.done[l] = true;
                let fin = if status == SolveStatus::NumericalError {
                    let mut sol = crate::reference::nan_solution(self.d.nx, self.d.nu, n);
                    sol.iterations = it;
                    Finished {
                        sol,
                        y: None,
                        rho: ctl.rho[l],
                    }
                } else {
                    let mut sol = self
                        .recycle
                        .get_mut(l)
                        .map(std::mem::take)
                        .unwrap_or_default();
                    sol.polish_rounds = 0;
                    self.extract(l, &mut sol, probs.get(l).copied(), settings.rollout_states);
                    sol.status = status;
                    sol.iterations = it;
                    sol.residual = rms;
                    Finished {
                        sol,
                        y: Some(self.cur.iter().map(|c| c[l]).collect()),
                        rho: ctl.rho[l],
                    }
                };
                if let Some(f) = self.fin.get_mut(l) {
                    *f = Some(fin);
                }
            }
            if refactor && active > exit_at {
                self.factor(&ctl.rho);
                self.pack_inverses(settings.sparse_kernels);
            }
            if active == 0 || active <= exit_at {
                break;
            }
        }
    }
}

/// Per-lane sums of squared iterate changes of one iteration (scaled units, against the
/// extrapolated point): `total` = Σ(‖Δθ‖² + ‖Δβ‖² + ‖Δλ‖² + ‖Δz‖² + ‖Δv‖² + ‖Δz − Δv‖²),
/// ‖Δλ‖ = ‖Δβ‖ (the
/// stop residual is settings ρ × total), `prim` = the dual-change part (= the primal
/// residuals x̄ − z, B̄Δu − v, z − v − Āx̄ − ē), `dual` = the copy-change part.
struct Sums<T: Real> {
    total: Lane<T>,
    prim: Lane<T>,
    dual: Lane<T>,
}

/// What a later-round block returns: its stopped envs (env index, result) and its still
/// running lanes.
type RoundOut<T> = (Vec<(usize, Finished<T>)>, Vec<LaneState<T>>);

/// Acceleration and stop state of a block's lanes.
struct Ctl<T: Real> {
    used: usize,
    /// Per-lane ADMM penalty.
    rho: Lane<T>,
    alpha: Lane<T>,
    r_prev: Lane<T>,
    /// Extrapolation coefficient of the next iteration (ĥ = cur + coef ∘ (cur − prev)).
    coef: Lane<T>,
    it: [u32; LANES],
    resid: [f64; LANES],
    done: [bool; LANES],
    ok: [bool; LANES],
}

/// A stopped lane: its solution and its final scaled iterate (the next warm start; `None`
/// for a numerical error).
struct Finished<T: Real> {
    sol: EnvSolution,
    y: Option<Vec<T>>,
    /// The lane's ρ at the end (its duals in `y` are scaled by it).
    rho: T,
}

/// A running lane of an interrupted block: everything its remaining iterations depend on
/// besides its problem (which is reloaded bit-identically).
struct LaneState<T: Real> {
    env: usize,
    cur: Vec<T>,
    /// The previous iterate (with `coef`, the extrapolated point of the next iteration).
    prev: Vec<T>,
    rho: T,
    alpha: T,
    r_prev: T,
    coef: T,
    it: u32,
    resid: f64,
}

/// Writes a stopped lane's final iterate into its warm-start block (`None`: no warm start).
fn store_lane<T: Real>(wb: &mut WarmBlock<T>, l: usize, y: Option<&[T]>, rho: T) {
    match y {
        Some(y) => {
            if let Some(r) = wb.rho.get_mut(l) {
                *r = rho;
            }
            for (w, v) in wb.y.iter_mut().zip(y) {
                if let Some(slot) = w.get_mut(l) {
                    *slot = *v;
                }
            }
            if let Some(v) = wb.valid.get_mut(l) {
                *v = true;
            }
        }
        None => {
            if let Some(v) = wb.valid.get_mut(l) {
                *v = false;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Lane, Madd, Pattern, Plain, gemv_acc, mat_acc_body, tri};
    use crate::pimpc::LANES;

    fn random_lane(state: &mut u64) -> Lane<f32> {
        let mut lane = [0.0f32; LANES];
        for v in &mut lane {
            *state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            // 24 random bits to [-1, 1)
            *v = ((*state >> 40) as f32 / (1u64 << 23) as f32) - 1.0;
        }
        lane
    }

    fn bits(v: &[Lane<f32>]) -> Vec<u32> {
        v.iter().flatten().map(|x| x.to_bits()).collect()
    }

    fn check<M: Madd>(
        n: usize,
        stages: usize,
        m: &[Lane<f32>],
        pat: &Pattern,
        packed: &[Lane<f32>],
    ) {
        let mut state = 7 + n as u64;
        let x: Vec<Lane<f32>> = (0..n).map(|_| random_lane(&mut state)).collect();
        let y0: Vec<Lane<f32>> = (0..n).map(|_| random_lane(&mut state)).collect();
        for st in 0..stages {
            let mut dense = y0.clone();
            gemv_acc::<f32, M>(&mut dense, &m[st * n * n..(st + 1) * n * n], &x, n);
            let mut sym = y0.clone();
            mat_acc_body::<f32, M>(&mut sym, pat, packed, m, st, &x);
            assert_eq!(bits(&sym), bits(&dense), "n {n}, stage {st}");
        }
    }

    /// The symmetric kernel reads the packed lower triangle in the dense kernel's order: the
    /// same bits as `gemv_acc` on the mirrored matrix, for sizes with and without a remainder
    /// of four rows, with separate and with fused multiply-adds. Unless asked for symmetry,
    /// `Pattern::detect` keeps a dense matrix dense (nothing packed).
    #[test]
    fn symmetric_kernel_matches_the_dense_one_bit_for_bit() {
        let mut state = 1u64;
        for n in [1, 3, 4, 9, 12, 21] {
            let stages = 3;
            let mut m = vec![[0.0f32; LANES]; stages * n * n];
            for st in 0..stages {
                for i in 0..n {
                    for j in 0..=i {
                        let v = random_lane(&mut state);
                        m[st * n * n + i * n + j] = v;
                        m[st * n * n + j * n + i] = v;
                    }
                }
            }
            let mut packed = Vec::new();
            let pat = Pattern::detect(&m, stages, (n, n), true, true, &mut packed);
            assert!(pat.sym, "n {n}");
            assert_eq!(packed.len(), stages * tri(n));
            check::<Plain>(n, stages, &m, &pat, &packed);
            #[cfg(target_arch = "x86_64")]
            check::<super::Fused>(n, stages, &m, &pat, &packed);
            let pat = Pattern::detect(&m, stages, (n, n), true, false, &mut packed);
            assert!(pat.dense && !pat.sym && packed.is_empty(), "n {n}");
        }
    }
}
