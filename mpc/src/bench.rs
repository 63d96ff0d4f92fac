//! The `mpcrl bench mpc` benchmark: batched π^n MPC on centroidal QPs against Clarabel solving
//! the same problems sequentially, measured in one run.

use std::time::Instant;

use crate::MpcError;
use crate::centroidal::{
    CentroidalInput, CentroidalParams, CentroidalPlan, NX, build_centroidal_problem,
};
use crate::pimpc::{PiMpcSettings, PiMpcSolver, StepForm, WarmStart};
use crate::problem::MpcProblem;
use crate::reference::{ClarabelSettings, solve_clarabel};
use crate::solution::EnvSolution;

/// Benchmark configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchConfig {
    /// Env counts to run.
    pub envs: Vec<usize>,
    /// Horizons to run.
    pub horizons: Vec<usize>,
    /// Fixed iteration count of the cold solve (default 200, the MPC-RL setting).
    pub cold_iters: u32,
    /// Residual tolerance of the warm-started closed-loop solve (default 2.5e-2, the planner default).
    pub warm_eps: f64,
    /// Iteration cap of the warm-started solve (default 200).
    pub warm_max_iter: u32,
    /// ADMM penalty (default 3.0, the centroidal planner default).
    pub rho: f64,
    /// Input scaling factor (default 0.05, the centroidal planner default; 1.0 = reference).
    pub input_scale: f64,
    /// Over-relaxation α of both solves (default 1.0 = none; `PiMpcSettings::relaxation`).
    pub relaxation: f64,
    /// Residual-balancing ρ in both solves (default false; `PiMpcSettings::adaptive_rho`).
    pub adaptive_rho: bool,
    /// How the x̄ step applies H_k in both solves (default low-rank;
    /// `PiMpcSettings::state_step`).
    pub state_step: StepForm,
    /// How the Δu step applies M_k⁻¹ in both solves (default dense;
    /// `PiMpcSettings::input_step`).
    pub input_step: StepForm,
    /// Active-set polish rounds of two more cases (default 16; 0 = neither): "cold+p", the cold
    /// solve followed by `PiMpcSettings::final_polish_rounds`, and "polish", the warm
    /// closed-loop solve with `PiMpcSettings::polish_rounds`.
    pub polish_rounds: u32,
    /// How many envs Clarabel solves (sequentially); its time is scaled to the full batch
    /// (default 64; 0 = all).
    pub clarabel_sample: usize,
    /// Seed of the random centroidal states and commands.
    pub seed: u64,
    /// Rounds of [`run_scaling`] (default 5; 0 = none): alternated cold solves of every
    /// horizon, whose per-round ratios give the cost against N on a host whose speed drifts.
    pub scaling_rounds: usize,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            envs: vec![1, 64, 512, 4096],
            horizons: vec![10, 30, 50],
            cold_iters: 200,
            warm_eps: 2.5e-2,
            warm_max_iter: 200,
            rho: 3.0,
            input_scale: 0.05,
            relaxation: 1.0,
            adaptive_rho: false,
            state_step: StepForm::LowRank,
            input_step: StepForm::Dense,
            polish_rounds: 16,
            clarabel_sample: 64,
            seed: 0,
            scaling_rounds: 5,
        }
    }
}

/// One measured case.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchRow {
    /// Env count.
    pub envs: usize,
    /// Horizon N.
    pub horizon: usize,
    /// `"cold"` (fixed iterations, zero start), `"cold+p"` (the cold solve, then the
    /// active-set polish from its own active set; its time includes both, its `iters` are the
    /// ADMM iterations, so its GFLOP/s count the ADMM work over both), `"warm"` (closed loop, shifted warm start, residual stop) or
    /// `"polish"` (the warm solve with the active-set polish first; its `iters` are the ADMM
    /// iterations of the envs the polish left to ADMM, 0 for the others).
    pub mode: &'static str,
    /// Wall time of one batched solve (median of the repeats), s.
    pub time_secs: f64,
    /// Median iterations per env.
    pub iters_median: f64,
    /// Share of the envs that the active-set polish solved (0 in the cases without it).
    pub polished_share: f64,
    /// Median final residual.
    pub residual_median: f64,
    /// Median over the Clarabel sample of ‖u₀ − u₀*‖ / max(‖u₀*‖, 1).
    pub u0_rel_err_median: f64,
    /// Max over the sample of the CoM trajectory error (m).
    pub com_err_max_m: f64,
    /// Median over the sample of each env's max CoM trajectory error (m).
    pub com_err_median_m: f64,
    /// Clarabel sequential time for the whole batch (s), scaled from the sample.
    pub clarabel_secs: f64,
    /// Envs Clarabel actually solved.
    pub clarabel_envs: usize,
    /// Arithmetic rate of the solver's iterations (GFLOP/s, counted operations of this
    /// implementation, see `flops_per_stage_iteration`).
    pub gflops: f64,
}

/// Floating-point operations of one ADMM iteration of one (env, stage) in this implementation,
/// counting A_k and B_k as dense: Āx̄ and Āᵀy through A and B (2·(2nx² + 2nx·nu)), B̄Δu and
/// B̄ᵀw (2·2nx·nu), the Δu step, the x̄ step and ≈ 30 n̄ elementwise operations. The dense x̄
/// step is the dense H_k (2n̄²); the low-rank one replaces it and the Āᵀy product by G_k D⁻¹r₀
/// and G_kᵀs (2·2nx·n̄), the dense S_k⁻¹ (2nx²) and two diagonal scalings (2n̄). The dense Δu
/// step is the dense M_k⁻¹ (2nu²); the low-rank one is B_k(ŵ ∘ w_u) (2nx·nu), the dense
/// (ρS_k)⁻¹ (2nx²) and two diagonal scalings (2nu), its B_kᵀy taking the place of B̄ᵀw's B_kᵀw_x.
pub fn flops_per_stage_iteration(
    nx: usize,
    nu: usize,
    state_step: StepForm,
    input_step: StepForm,
) -> f64 {
    let nb = nx + nu;
    let common = 4 * nx * nx + 8 * nx * nu + 30 * nb;
    let x_step = match state_step {
        StepForm::Dense => 2 * nb * nb,
        // 2·2nx·n̄ + 2nx² + 2n̄ minus the Āᵀy product (2nx² + 2nx·nu) counted in `common`
        StepForm::LowRank => 4 * nx * nx + 2 * nx * nu + 2 * nb,
    };
    let u_step = match input_step {
        StepForm::Dense => 2 * nu * nu,
        StepForm::LowRank => 2 * nx * nu + 2 * nx * nx + 2 * nu,
    };
    (common + x_step + u_step) as f64
}

/// SplitMix64 for reproducible benchmark inputs.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Random walking states and commands in the training ranges (spec §3.4).
pub fn random_inputs(params: &CentroidalParams, envs: usize, seed: u64) -> Vec<CentroidalInput> {
    let mut rng = Rng(seed);
    (0..envs)
        .map(|_| {
            let mut inp = CentroidalInput::standing(params);
            let m = params.mass_kg as f32;
            let (vx, vy, wz) = (
                rng.uniform(-0.5, 1.0) as f32,
                rng.uniform(-0.75, 0.75) as f32,
                rng.uniform(-1.0, 1.0) as f32,
            );
            inp.command_body = [vx, vy, wz];
            inp.gait_phase_rad = rng.uniform(0.0, std::f64::consts::TAU) as f32;
            inp.base_yaw_rad = rng.uniform(-3.1, 3.1) as f32;
            inp.com_world_m = [
                rng.uniform(-2.0, 2.0) as f32,
                rng.uniform(-2.0, 2.0) as f32,
                inp.com_world_m[2] + rng.uniform(-0.03, 0.03) as f32,
            ];
            let (s, c) = inp.base_yaw_rad.sin_cos();
            let h = params.hip_offset_m as f32;
            for (f, side) in [(0usize, 1.0f32), (1, -1.0)] {
                inp.foot_pos_world_m[f] = [
                    inp.com_world_m[0] - side * h * s + rng.uniform(-0.1, 0.1) as f32,
                    inp.com_world_m[1] + side * h * c + rng.uniform(-0.1, 0.1) as f32,
                    0.0,
                ];
            }
            let sc = rng.uniform(0.7, 1.1) as f32;
            inp.lin_mom_world_kgmps = [
                m * (vx * c - vy * s) * sc,
                m * (vx * s + vy * c) * sc,
                rng.uniform(-2.0, 2.0) as f32,
            ];
            inp.ang_mom_world_kgm2ps = [
                rng.uniform(-1.0, 1.0) as f32,
                rng.uniform(-1.0, 1.0) as f32,
                rng.uniform(-0.5, 0.5) as f32,
            ];
            inp
        })
        .collect()
}

/// The closed-loop next batch: each input moved one MPC step along its plan
/// ([`advance_inputs`]) and its problem rebuilt with the plan's first input as the previous one.
pub fn next_problems(
    params: &CentroidalParams,
    inputs: &mut [CentroidalInput],
    sols: &[EnvSolution],
) -> Vec<MpcProblem> {
    advance_inputs(params, inputs, sols);
    inputs
        .iter()
        .zip(sols)
        .map(|(i, s)| {
            build_centroidal_problem(params, i, s.u.first().map(Vec::as_slice).unwrap_or(&[])).0
        })
        .collect()
}

/// A closed loop on the planner: each input moves `tau_secs` along its plan (CoM and momenta
/// sampled there, momenta scaled by 1 + `momentum_noise`·u with u from `uniform_pm1` in [−1, 1]
/// to mimic model mismatch, the first planned foothold as the new stance foot, the gait phase
/// and yaw advanced).
pub fn advance_along_plans(
    params: &CentroidalParams,
    inputs: &mut [CentroidalInput],
    plans: &[CentroidalPlan],
    tau_secs: f32,
    momentum_noise: f32,
    uniform_pm1: &mut impl FnMut() -> f32,
) {
    for (inp, pl) in inputs.iter_mut().zip(plans) {
        if let Some(s) = pl.sample(tau_secs) {
            inp.com_world_m = s.com_world_m;
            for i in 0..3 {
                inp.lin_mom_world_kgmps[i] =
                    s.lin_mom_world_kgmps[i] * (1.0 + momentum_noise * uniform_pm1());
                inp.ang_mom_world_kgm2ps[i] =
                    s.ang_mom_world_kgm2ps[i] * (1.0 + momentum_noise * uniform_pm1());
            }
        }
        if let Some(f) = pl.contact.footholds_world_m.get(1) {
            inp.foot_pos_world_m = *f;
        }
        inp.gait_phase_rad +=
            (std::f64::consts::TAU * f64::from(tau_secs) / params.gait_period_secs) as f32;
        inp.base_yaw_rad += inp.command_body[2] * tau_secs;
    }
}

/// Moves each input one MPC step along its plan: x̂₁ becomes the new measurement, and the feet
/// stand where the plan has them at stage 1 (a foot that lands there is at its planned
/// foothold, as in [`advance_along_plans`]; the others do not move).
pub fn advance_inputs(
    params: &CentroidalParams,
    inputs: &mut [CentroidalInput],
    sols: &[EnvSolution],
) {
    for (inp, sol) in inputs.iter_mut().zip(sols) {
        // the footholds depend on the input only, not on the previous applied input
        let (_, contact) = build_centroidal_problem(params, inp, &[]);
        if let Some(f) = contact.footholds_world_m.get(1) {
            inp.foot_pos_world_m = *f;
        }
        if let Some(x) = sol
            .x
            .first()
            .filter(|x| x.len() == NX && x.iter().all(|v| v.is_finite()))
        {
            let f = |i: usize| x.get(i).copied().unwrap_or(0.0) as f32;
            inp.com_world_m = [f(0), f(1), f(2)];
            inp.lin_mom_world_kgmps = [f(3), f(4), f(5)];
            inp.ang_mom_world_kgm2ps = [f(6), f(7), f(8)];
        }
        inp.gait_phase_rad +=
            (std::f64::consts::TAU * params.dt_secs / params.gait_period_secs) as f32;
        inp.base_yaw_rad += inp.command_body[2] * params.dt_secs as f32;
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| !x.is_nan());
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v.get(n / 2).copied().unwrap_or(f64::NAN),
        n => {
            (v.get(n / 2 - 1).copied().unwrap_or(f64::NAN)
                + v.get(n / 2).copied().unwrap_or(f64::NAN))
                / 2.0
        }
    }
}

/// Accuracy of `sols` against Clarabel on the first `k` problems; returns (median rel u0
/// error, max CoM error, median per-env CoM error, Clarabel seconds for those k).
fn accuracy(
    problems: &[MpcProblem],
    sols: &[EnvSolution],
    k: usize,
) -> Result<(f64, f64, f64, f64), MpcError> {
    let settings = ClarabelSettings::default();
    let t = Instant::now();
    let refs: Vec<EnvSolution> = problems
        .iter()
        .take(k)
        .enumerate()
        .map(|(i, p)| solve_clarabel(p, i, &settings))
        .collect::<Result<_, _>>()?;
    let secs = t.elapsed().as_secs_f64();
    let mut rel = Vec::new();
    let mut com: f64 = 0.0;
    let mut com_env = Vec::new();
    for (a, r) in sols.iter().zip(&refs) {
        let Some((u0_rel, com_err)) = errors_against(a, r) else {
            continue;
        };
        rel.push(u0_rel);
        com = com.max(com_err);
        com_env.push(com_err);
    }
    Ok((median(rel), com, median(com_env), secs))
}

/// One env's accuracy against an exact solution: the relative first-input error
/// ‖u₀ − u₀*‖ / max(‖u₀*‖, 1) and the largest CoM error (the first three states) over the
/// trajectory, in metres. `None` when either solution has no inputs.
pub fn errors_against(sol: &EnvSolution, exact: &EnvSolution) -> Option<(f64, f64)> {
    let (ua, ur) = (sol.u.first()?, exact.u.first()?);
    let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|x| x * x).sum::<f64>().sqrt();
    let d = norm(&mut ua.iter().zip(ur).map(|(p, q)| p - q));
    let nr = norm(&mut ur.iter().copied());
    let mut com: f64 = 0.0;
    for (xa, xr) in sol.x.iter().zip(&exact.x) {
        for (p, q) in xa.iter().zip(xr).take(3) {
            com = com.max((p - q).abs());
        }
    }
    Some((d / nr.max(1.0), com))
}

fn timed_solve(
    solver: &mut PiMpcSolver<f32>,
    problems: &[MpcProblem],
    warm: WarmStart,
    repeats: usize,
    before_each: &mut dyn FnMut(&mut PiMpcSolver<f32>),
) -> Result<(f64, Vec<EnvSolution>), MpcError> {
    let mut times = Vec::new();
    let mut sols = Vec::new();
    for _ in 0..repeats.max(1) {
        before_each(solver);
        let t = Instant::now();
        let s = solver.solve(problems, warm)?;
        times.push(t.elapsed().as_secs_f64());
        sols = s.to_vec();
    }
    Ok((median(times), sols))
}

/// The cold case's settings: fixed iterations (`cold_iters`, eps 0) from a zero start.
fn cold_settings(cfg: &BenchConfig) -> PiMpcSettings {
    PiMpcSettings {
        rho: cfg.rho,
        input_scale: cfg.input_scale,
        eps: 0.0,
        max_iter: cfg.cold_iters,
        relaxation: cfg.relaxation,
        adaptive_rho: cfg.adaptive_rho,
        state_step: cfg.state_step,
        input_step: cfg.input_step,
        ..PiMpcSettings::default()
    }
}

/// Runs every (envs, horizon) case: a cold solve with a fixed iteration count and a
/// warm-started closed-loop solve with a residual stop, each checked against Clarabel.
pub fn run_bench(
    cfg: &BenchConfig,
    mut progress: impl FnMut(&BenchRow),
) -> Result<Vec<BenchRow>, MpcError> {
    let mut rows = Vec::new();
    for &n in &cfg.horizons {
        for &envs in &cfg.envs {
            let params = CentroidalParams {
                horizon_steps: n,
                ..CentroidalParams::themis()
            };
            let nu = params.nu();
            let mut inputs = random_inputs(&params, envs, cfg.seed);
            let problems: Vec<MpcProblem> = inputs
                .iter()
                .map(|i| build_centroidal_problem(&params, i, &vec![0.0; nu]).0)
                .collect();
            let sample = if cfg.clarabel_sample == 0 {
                envs
            } else {
                cfg.clarabel_sample.min(envs)
            };
            let repeats = if envs * n <= 5120 { 5 } else { 1 };
            let flops = flops_per_stage_iteration(NX, nu, cfg.state_step, cfg.input_step)
                * (n * envs) as f64;

            let cold = cold_settings(cfg);
            // a measured case: its solutions checked against Clarabel on the sample
            let measured = |mode: &'static str,
                            time_secs: f64,
                            probs: &[MpcProblem],
                            sols: &[EnvSolution]|
             -> Result<BenchRow, MpcError> {
                let (rel, com, com_med, csecs) = accuracy(probs, sols, sample)?;
                let it = median(sols.iter().map(|s| s.iterations as f64).collect());
                Ok(BenchRow {
                    envs,
                    horizon: n,
                    mode,
                    time_secs,
                    iters_median: it,
                    polished_share: sols.iter().filter(|s| s.polish_rounds > 0).count() as f64
                        / sols.len().max(1) as f64,
                    residual_median: median(sols.iter().map(|s| s.residual).collect()),
                    u0_rel_err_median: rel,
                    com_err_max_m: com,
                    com_err_median_m: com_med,
                    clarabel_secs: csecs * envs as f64 / sample.max(1) as f64,
                    clarabel_envs: sample,
                    gflops: flops * it / time_secs / 1e9,
                })
            };
            let mut solver = PiMpcSolver::<f32>::new(cold, envs, NX, nu, n)?;
            // the cold solve, then the same solve followed by the final polish from its own
            // active set (exact where the KKT check passes)
            let modes = [("cold", 0), ("cold+p", cfg.polish_rounds)];
            for (mode, final_polish_rounds) in modes {
                if mode == "cold+p" && final_polish_rounds == 0 {
                    continue;
                }
                solver.set_settings(PiMpcSettings {
                    final_polish_rounds,
                    ..cold
                })?;
                let (t, sols) = timed_solve(
                    &mut solver,
                    &problems,
                    WarmStart::Cold,
                    repeats,
                    &mut |_| {},
                )?;
                let row = measured(mode, t, &problems, &sols)?;
                progress(&row);
                rows.push(row);
            }

            // warm closed loop: converge, step along the plan, re-plan warm-started
            let warm = PiMpcSettings {
                rho: cfg.rho,
                input_scale: cfg.input_scale,
                eps: cfg.warm_eps,
                max_iter: cfg.warm_max_iter,
                relaxation: cfg.relaxation,
                adaptive_rho: cfg.adaptive_rho,
                state_step: cfg.state_step,
                input_step: cfg.input_step,
                ..PiMpcSettings::default()
            };
            solver.set_settings(warm)?;
            let first = solver.solve(&problems, WarmStart::Cold)?.to_vec();
            let next = next_problems(&params, &mut inputs, &first);
            // each repeat re-solves from the same warm start: restore it by re-running the first solve
            let mut restore = |s: &mut PiMpcSolver<f32>| {
                let _ = s.solve(&problems, WarmStart::Cold);
            };
            // the warm solve, then the same solve polished first (exact where the KKT check
            // passes)
            let modes = [("warm", 0), ("polish", cfg.polish_rounds)];
            for (mode, polish_rounds) in modes {
                if mode == "polish" && polish_rounds == 0 {
                    continue;
                }
                solver.set_settings(PiMpcSettings {
                    polish_rounds,
                    ..warm
                })?;
                let (t, sols) = timed_solve(
                    &mut solver,
                    &next,
                    WarmStart::Shifted,
                    repeats,
                    &mut restore,
                )?;
                let row = measured(mode, t, &next, &sols)?;
                progress(&row);
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// Median, smallest and largest of a set of per-round ratios.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RatioStats {
    /// Median of the ratios.
    pub median: f64,
    /// Smallest ratio.
    pub min: f64,
    /// Largest ratio.
    pub max: f64,
}

impl RatioStats {
    /// The statistics of `ratios` (NaN entries ignored; all NaN where none is left).
    pub fn of(ratios: &[f64]) -> Self {
        let finite: Vec<f64> = ratios.iter().copied().filter(|r| !r.is_nan()).collect();
        let fold = |init: f64, f: fn(f64, f64) -> f64| {
            if finite.is_empty() {
                f64::NAN
            } else {
                finite.iter().copied().fold(init, f)
            }
        };
        Self {
            median: median(finite.clone()),
            min: fold(f64::INFINITY, f64::min),
            max: fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// One horizon of the scaling measurement ([`run_scaling`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ScalingRow {
    /// Env count.
    pub envs: usize,
    /// Horizon N.
    pub horizon: usize,
    /// The smallest horizon of the run: the ratios' denominator.
    pub base_horizon: usize,
    /// Wall seconds of this horizon's cold solve in each round.
    pub wall_secs: Vec<f64>,
    /// CPU seconds (all threads, [`process_cpu_secs`]) of the same solves; NaN where the
    /// process's CPU time is not readable.
    pub cpu_secs: Vec<f64>,
    /// Per round, this horizon's wall time over the base horizon's in the same round.
    pub wall_ratio: RatioStats,
    /// Per round, the same ratio of CPU times.
    pub cpu_ratio: RatioStats,
}

impl ScalingRow {
    /// The ratio that cost exactly linear in N would give, N / N_base.
    pub fn linear_ratio(&self) -> f64 {
        self.horizon as f64 / self.base_horizon.max(1) as f64
    }
}

/// The cost of the cold solve against the horizon, measured so that a drifting host speed
/// cancels: for each env count, one solver per horizon (the cold case of [`run_bench`]:
/// `cold_iters` iterations from a zero start) and `scaling_rounds` rounds, each solving
/// every horizon once, back to back — in ascending order in even rounds and descending in
/// odd ones, so a drift within a round falls on both sides alike. Each horizon's time is
/// divided by the smallest horizon's time of the same round; the rows give the median,
/// smallest and largest of those per-round ratios. Empty with fewer than two horizons or
/// no rounds. Every solver solves once untimed first. All horizons' solvers and problems of
/// one env count are held at once (≈ 0.9 GB peak for 4096 envs × N = 10, 30, 50).
pub fn run_scaling(
    cfg: &BenchConfig,
    mut progress: impl FnMut(&ScalingRow),
) -> Result<Vec<ScalingRow>, MpcError> {
    let mut horizons = cfg.horizons.clone();
    horizons.sort_unstable();
    horizons.dedup();
    let mut rows = Vec::new();
    let Some(&base_horizon) = horizons.first() else {
        return Ok(rows);
    };
    if horizons.len() < 2 || cfg.scaling_rounds == 0 {
        return Ok(rows);
    }
    let settings = cold_settings(cfg);
    for &envs in &cfg.envs {
        let mut cases = Vec::with_capacity(horizons.len());
        for &n in &horizons {
            let params = CentroidalParams {
                horizon_steps: n,
                ..CentroidalParams::themis()
            };
            let nu = params.nu();
            let problems: Vec<MpcProblem> = random_inputs(&params, envs, cfg.seed)
                .iter()
                .map(|i| build_centroidal_problem(&params, i, &vec![0.0; nu]).0)
                .collect();
            let mut solver = PiMpcSolver::<f32>::new(settings, envs, NX, nu, n)?;
            solver.solve(&problems, WarmStart::Cold)?;
            cases.push((solver, problems));
        }
        let rounds = cfg.scaling_rounds;
        let mut wall = vec![vec![f64::NAN; rounds]; horizons.len()];
        let mut cpu = vec![vec![f64::NAN; rounds]; horizons.len()];
        for r in 0..rounds {
            let order: Vec<usize> = if r % 2 == 0 {
                (0..horizons.len()).collect()
            } else {
                (0..horizons.len()).rev().collect()
            };
            for h in order {
                let Some((solver, problems)) = cases.get_mut(h) else {
                    continue;
                };
                let c = process_cpu_secs();
                let t = Instant::now();
                solver.solve(problems, WarmStart::Cold)?;
                let secs = t.elapsed().as_secs_f64();
                let cpu_secs = process_cpu_secs() - c;
                if let (Some(w), Some(c)) = (
                    wall.get_mut(h).and_then(|v| v.get_mut(r)),
                    cpu.get_mut(h).and_then(|v| v.get_mut(r)),
                ) {
                    *w = secs;
                    *c = cpu_secs;
                }
            }
        }
        let per_round = |times: &[Vec<f64>], h: usize| -> Vec<f64> {
            match (times.get(h), times.first()) {
                (Some(t), Some(base)) => t.iter().zip(base).map(|(a, b)| a / b).collect(),
                _ => Vec::new(),
            }
        };
        for (h, &n) in horizons.iter().enumerate() {
            let row = ScalingRow {
                envs,
                horizon: n,
                base_horizon,
                wall_secs: wall.get(h).cloned().unwrap_or_default(),
                cpu_secs: cpu.get(h).cloned().unwrap_or_default(),
                wall_ratio: RatioStats::of(&per_round(&wall, h)),
                cpu_ratio: RatioStats::of(&per_round(&cpu, h)),
            };
            progress(&row);
            rows.push(row);
        }
    }
    Ok(rows)
}

/// Header of the scaling table printed by `mpcrl bench mpc` (after [`table_header`]'s table).
pub fn scaling_header(cfg: &BenchConfig) -> String {
    format!(
        "cold {} iterations against the horizon: {} rounds, horizons alternated; per-round ratio to the smallest N, median [min, max]\n{:>6} {:>4} {:>13} {:>22} {:>13} {:>22} {:>7}",
        cfg.cold_iters,
        cfg.scaling_rounds,
        "envs",
        "N",
        "wall med[ms]",
        "wall ratio",
        "CPU med[ms]",
        "CPU ratio",
        "linear"
    )
}

/// One line of the scaling table.
pub fn scaling_row(r: &ScalingRow) -> String {
    let stats = |s: &RatioStats| format!("{:.2} [{:.2}, {:.2}]", s.median, s.min, s.max);
    format!(
        "{:>6} {:>4} {:>13.2} {:>22} {:>13.2} {:>22} {:>7.2}",
        r.envs,
        r.horizon,
        median(r.wall_secs.clone()) * 1e3,
        stats(&r.wall_ratio),
        median(r.cpu_secs.clone()) * 1e3,
        stats(&r.cpu_ratio),
        r.linear_ratio()
    )
}

/// CPU seconds used so far by all threads of this process (the sum of
/// `/proc/self/task/*/schedstat`, nanosecond resolution; NaN where that is not readable). The
/// probes and benches time with it because on a shared host CPU time is steadier than wall time.
pub fn process_cpu_secs() -> f64 {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    dir.filter_map(Result::ok)
        .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
        .filter_map(|s| {
            s.split_whitespace()
                .next()
                .and_then(|v| v.parse::<f64>().ok())
        })
        .sum::<f64>()
        / 1e9
}

/// Number of rayon worker threads the solver uses.
pub fn threads() -> usize {
    rayon::current_num_threads()
}

/// Header of the table printed by `mpcrl bench mpc`.
pub fn table_header() -> String {
    format!(
        "{:>6} {:>4} {:>6} {:>11} {:>6} {:>9} {:>9} {:>10} {:>12} {:>12} {:>13} {:>9} {:>8}",
        "envs",
        "N",
        "mode",
        "batch [ms]",
        "iters",
        "polished",
        "residual",
        "u0 relerr",
        "CoM med[mm]",
        "CoM max[mm]",
        "Clarabel [s]",
        "speed-up",
        "GFLOP/s"
    )
}

/// One table line.
pub fn table_row(r: &BenchRow) -> String {
    format!(
        "{:>6} {:>4} {:>6} {:>11.2} {:>6.0} {:>8.1}% {:>9.1e} {:>10.1e} {:>12.3} {:>12.2} {:>13.3} {:>8.1}x {:>8.1}",
        r.envs,
        r.horizon,
        r.mode,
        r.time_secs * 1e3,
        r.iters_median,
        r.polished_share * 100.0,
        r.residual_median,
        r.u0_rel_err_median,
        r.com_err_median_m * 1e3,
        r.com_err_max_m * 1e3,
        r.clarabel_secs,
        r.clarabel_secs / r.time_secs,
        r.gflops
    )
}
