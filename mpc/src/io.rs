//! File-level actions behind `mpcrl mpc solve`: read a batch, solve it, write the solutions,
//! optionally check against the Clarabel reference.

use std::path::Path;

use crate::MpcError;
use crate::pimpc::{PiMpcSettings, PiMpcSolver, WarmStart};
use crate::problem::ProblemBatch;
use crate::reference::{ClarabelSettings, solve_clarabel_batch};
use crate::solution::{EnvSolution, SolutionBatch, SolveStatus};

/// Which backend solves a batch file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// π^n MPC in f32.
    PiMpcF32,
    /// π^n MPC in f64.
    PiMpcF64,
    /// Clarabel, sequentially.
    Clarabel,
}

/// Reads and validates a batch JSON file.
pub fn read_batch(path: &Path) -> Result<ProblemBatch, MpcError> {
    let text = std::fs::read_to_string(path).map_err(|error| MpcError::Io {
        path: path.display().to_string(),
        error,
    })?;
    let batch: ProblemBatch = serde_json::from_str(&text).map_err(|error| MpcError::Json {
        context: format!("reading {}", path.display()),
        error,
    })?;
    batch.validate()?;
    Ok(batch)
}

/// Solves a batch with the chosen backend (cold start).
pub fn solve_batch(
    batch: &ProblemBatch,
    backend: Backend,
    settings: PiMpcSettings,
) -> Result<SolutionBatch, MpcError> {
    let (nx, nu, n) = batch
        .problems
        .first()
        .map(|p| (p.nx, p.nu, p.horizon_steps))
        .unwrap_or((1, 1, 1));
    let envs = batch.problems.len();
    let (solver, solutions) = match backend {
        Backend::PiMpcF32 => {
            let mut s = PiMpcSolver::<f32>::new(settings, envs, nx, nu, n)?;
            (
                "pimpc-f32",
                s.solve(&batch.problems, WarmStart::Cold)?.to_vec(),
            )
        }
        Backend::PiMpcF64 => {
            let mut s = PiMpcSolver::<f64>::new(settings, envs, nx, nu, n)?;
            (
                "pimpc-f64",
                s.solve(&batch.problems, WarmStart::Cold)?.to_vec(),
            )
        }
        Backend::Clarabel => (
            "clarabel",
            solve_clarabel_batch(&batch.problems, &ClarabelSettings::default())?,
        ),
    };
    Ok(SolutionBatch {
        solver: solver.into(),
        solutions,
    })
}

/// Writes solutions as JSON.
pub fn write_solutions(path: &Path, sols: &SolutionBatch) -> Result<(), MpcError> {
    let text = sols.to_json()?;
    std::fs::write(path, text).map_err(|error| MpcError::Io {
        path: path.display().to_string(),
        error,
    })
}

/// Per-env comparison with the reference.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckRow {
    /// Env index.
    pub env: usize,
    /// Status of the checked solution.
    pub status: SolveStatus,
    /// Status of the reference.
    pub reference_status: SolveStatus,
    /// max |u − u*| over the horizon.
    pub max_input_diff: f64,
    /// max |x − x*| over the horizon.
    pub max_state_diff: f64,
}

/// Compares solutions with Clarabel's on the same batch.
pub fn check_against_reference(
    batch: &ProblemBatch,
    sols: &[EnvSolution],
) -> Result<Vec<CheckRow>, MpcError> {
    let refs = solve_clarabel_batch(&batch.problems, &ClarabelSettings::default())?;
    let diff = |a: &[Vec<f64>], b: &[Vec<f64>]| {
        a.iter()
            .zip(b)
            .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs()))
            .fold(0.0, f64::max)
    };
    Ok(sols
        .iter()
        .zip(&refs)
        .enumerate()
        .map(|(env, (s, r))| CheckRow {
            env,
            status: s.status,
            reference_status: r.status,
            max_input_diff: diff(&s.u, &r.u),
            max_state_diff: diff(&s.x, &r.x),
        })
        .collect())
}
