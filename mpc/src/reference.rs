//! Exact reference: the same [`MpcProblem`] as a sparse QP/SOCP solved by Clarabel.
//!
//! Variables w = [x_1 … x_N, u_0 … u_{N−1}]; dynamics are equality rows (zero cone), finite
//! box bounds are nonnegative-cone rows, pyramid faces are nonnegative rows and each exact
//! friction cone is a 3-dimensional second-order cone (μ f_z, f_x, f_y).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use crate::MpcError;
use crate::problem::{ConeKind, MpcProblem, NO_BOUND};
use crate::solution::{EnvSolution, SolveStatus};

/// Settings of the Clarabel reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClarabelSettings {
    /// Interior-point iteration cap (Clarabel default 200).
    pub max_iter: u32,
    /// Feasibility and gap tolerance (Clarabel default 1e-8).
    pub tol: f64,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        Self {
            max_iter: 200,
            tol: 1e-8,
        }
    }
}

/// Triplet builder.
#[derive(Default)]
struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl Triplets {
    fn push(&mut self, r: usize, c: usize, v: f64) {
        if v != 0.0 {
            self.rows.push(r);
            self.cols.push(c);
            self.vals.push(v);
        }
    }
}

/// Solves one problem with Clarabel. `env` is used in error messages only.
///
/// Returns an error only for invalid problems; non-finite data gives
/// [`SolveStatus::NumericalError`] with NaN outputs.
pub fn solve_clarabel(
    problem: &MpcProblem,
    env: usize,
    settings: &ClarabelSettings,
) -> Result<EnvSolution, MpcError> {
    problem.validate(env)?;
    let (nx, nu, n) = (problem.nx, problem.nu, problem.horizon_steps);
    if !problem.is_finite() {
        return Ok(nan_solution(nx, nu, n));
    }
    let nvar = n * (nx + nu);
    let xi = |k: usize, i: usize| (k - 1) * nx + i; // k = 1..N
    let ui = |k: usize, j: usize| n * nx + k * nu + j; // k = 0..N-1
    let w = &problem.weights;

    // Cost.
    let mut p = Triplets::default();
    let mut q = vec![0.0; nvar];
    let add_q = |q: &mut Vec<f64>, i: usize, v: f64| {
        if let Some(slot) = q.get_mut(i) {
            *slot += v;
        }
    };
    for k in 1..=n {
        let qd = if k == n { &w.qf_diag } else { &w.q_diag };
        let r = problem.x_ref.get(k - 1).map(Vec::as_slice).unwrap_or(&[]);
        for i in 0..nx {
            let qi = qd.get(i).copied().unwrap_or(0.0);
            p.push(xi(k, i), xi(k, i), qi);
            add_q(&mut q, xi(k, i), -qi * r.get(i).copied().unwrap_or(0.0));
        }
    }
    for k in 0..n {
        let ur = problem.u_ref.get(k).map(Vec::as_slice).unwrap_or(&[]);
        for j in 0..nu {
            let rj = w.r_diag.get(j).copied().unwrap_or(0.0);
            let dj = w.r_rate_diag.get(j).copied().unwrap_or(0.0);
            let mut diag = rj + dj;
            add_q(&mut q, ui(k, j), -rj * ur.get(j).copied().unwrap_or(0.0));
            if k == 0 {
                add_q(
                    &mut q,
                    ui(k, j),
                    -dj * problem.u_prev.get(j).copied().unwrap_or(0.0),
                );
            } else {
                p.push(ui(k - 1, j), ui(k, j), -dj);
            }
            if k + 1 < n {
                diag += dj;
            }
            p.push(ui(k, j), ui(k, j), diag);
        }
    }

    // Constraints.
    let mut a = Triplets::default();
    let mut b = Vec::new();
    let mut row = 0;
    for k in 0..n {
        let ak = problem.a_k(k);
        let bk = problem.b.get(k).map(Vec::as_slice).unwrap_or(&[]);
        let ek = problem.e_k(k);
        for i in 0..nx {
            a.push(row, xi(k + 1, i), 1.0);
            let mut rhs = ek.get(i).copied().unwrap_or(0.0);
            for c in 0..nx {
                let aic = ak.get(i * nx + c).copied().unwrap_or(0.0);
                if k == 0 {
                    rhs += aic * problem.x0.get(c).copied().unwrap_or(0.0);
                } else {
                    a.push(row, xi(k, c), -aic);
                }
            }
            for j in 0..nu {
                a.push(row, ui(k, j), -bk.get(i * nu + j).copied().unwrap_or(0.0));
            }
            b.push(rhs);
            row += 1;
        }
    }
    let n_eq = row;
    let add_box =
        |a: &mut Triplets, b: &mut Vec<f64>, row: &mut usize, var: usize, lo: f64, hi: f64| {
            if hi < NO_BOUND {
                a.push(*row, var, 1.0);
                b.push(hi);
                *row += 1;
            }
            if lo > -NO_BOUND {
                a.push(*row, var, -1.0);
                b.push(-lo);
                *row += 1;
            }
        };
    for (k, (lo, hi)) in problem.x_min.iter().zip(&problem.x_max).enumerate() {
        for (i, (&l, &h)) in lo.iter().zip(hi).enumerate() {
            add_box(&mut a, &mut b, &mut row, xi(k + 1, i), l, h);
        }
    }
    for (k, (lo, hi)) in problem.u_min.iter().zip(&problem.u_max).enumerate() {
        for (j, (&l, &h)) in lo.iter().zip(hi).enumerate() {
            add_box(&mut a, &mut b, &mut row, ui(k, j), l, h);
        }
    }
    let mut soc_count = 0;
    if let Some(cones) = &problem.cones {
        match cones.kind {
            ConeKind::Pyramid => {
                for k in 0..n {
                    for g in &cones.groups {
                        for t in 0..2 {
                            for sign in [1.0, -1.0] {
                                // sign·f_t − μ f_z ≤ 0
                                a.push(row, ui(k, g.first_input + t), sign);
                                a.push(row, ui(k, g.first_input + 2), -g.mu);
                                b.push(0.0);
                                row += 1;
                            }
                        }
                    }
                }
            }
            ConeKind::SecondOrder => {
                for k in 0..n {
                    for g in &cones.groups {
                        // s = −A w = (μ f_z, f_x, f_y) ∈ SOC
                        a.push(row, ui(k, g.first_input + 2), -g.mu);
                        a.push(row + 1, ui(k, g.first_input), -1.0);
                        a.push(row + 2, ui(k, g.first_input + 1), -1.0);
                        b.extend([0.0; 3]);
                        row += 3;
                        soc_count += 1;
                    }
                }
            }
        }
    }
    let n_nonneg = row - n_eq - 3 * soc_count;
    let mut cones = vec![SupportedConeT::ZeroConeT(n_eq)];
    if n_nonneg > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_nonneg));
    }
    for _ in 0..soc_count {
        cones.push(SupportedConeT::SecondOrderConeT(3));
    }
    let pm = CscMatrix::new_from_triplets(nvar, nvar, p.rows, p.cols, p.vals);
    let am = CscMatrix::new_from_triplets(row, nvar, a.rows, a.cols, a.vals);
    let cs = DefaultSettings::<f64> {
        verbose: false,
        max_iter: settings.max_iter,
        tol_gap_abs: settings.tol,
        tol_gap_rel: settings.tol,
        tol_feas: settings.tol,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&pm, &q, &am, &b, &cones, cs).map_err(|e| MpcError::Reference {
            env,
            message: e.to_string(),
        })?;
    solver.solve();
    let status = match solver.solution.status {
        SolverStatus::Solved => SolveStatus::Solved,
        SolverStatus::AlmostSolved => SolveStatus::AlmostSolved,
        SolverStatus::PrimalInfeasible
        | SolverStatus::DualInfeasible
        | SolverStatus::AlmostPrimalInfeasible
        | SolverStatus::AlmostDualInfeasible => SolveStatus::Infeasible,
        SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::MaxIterations,
        _ => SolveStatus::NumericalError,
    };
    let sol = &solver.solution;
    let x = (1..=n)
        .map(|k| {
            (0..nx)
                .map(|i| sol.x.get(xi(k, i)).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let u = (0..n)
        .map(|k| {
            (0..nu)
                .map(|j| sol.x.get(ui(k, j)).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    Ok(EnvSolution {
        status,
        iterations: sol.iterations,
        residual: sol.r_prim,
        u,
        x,
        polish_rounds: 0,
    })
}

/// Solves every problem of a slice sequentially with Clarabel.
pub fn solve_clarabel_batch(
    problems: &[MpcProblem],
    settings: &ClarabelSettings,
) -> Result<Vec<EnvSolution>, MpcError> {
    crate::problem::validate_slice(problems)?;
    problems
        .iter()
        .enumerate()
        .map(|(env, p)| solve_clarabel(p, env, settings))
        .collect()
}

/// NaN outputs with [`SolveStatus::NumericalError`].
pub(crate) fn nan_solution(nx: usize, nu: usize, n: usize) -> EnvSolution {
    EnvSolution {
        status: SolveStatus::NumericalError,
        iterations: 0,
        residual: f64::NAN,
        u: vec![vec![f64::NAN; nu]; n],
        x: vec![vec![f64::NAN; nx]; n],
        polish_rounds: 0,
    }
}
