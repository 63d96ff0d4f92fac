//! Per-env solve results shared by all backends, and their JSON format.

use serde::{Deserialize, Serialize};

use crate::MpcError;

/// Outcome of one env's solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Residual below tolerance (π^n MPC) or Clarabel `Solved`.
    Solved,
    /// Clarabel `AlmostSolved` (reduced accuracy).
    AlmostSolved,
    /// Iteration cap reached before the residual tolerance; the last iterate is returned.
    #[default]
    MaxIterations,
    /// Clarabel found a certificate of (primal or dual) infeasibility.
    Infeasible,
    /// NaN/∞ in the input or in the iterates; outputs are NaN.
    NumericalError,
}

impl SolveStatus {
    /// Short lowercase name for tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Solved => "solved",
            Self::AlmostSolved => "almost_solved",
            Self::MaxIterations => "max_iterations",
            Self::Infeasible => "infeasible",
            Self::NumericalError => "numerical_error",
        }
    }
}

/// Solution of one env: inputs u_0 … u_{N−1} and predicted states x_1 … x_N.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct EnvSolution {
    /// Status.
    pub status: SolveStatus,
    /// Iterations used (ADMM iterations or Clarabel interior-point iterations).
    pub iterations: u32,
    /// Final residual: for π^n MPC the RMS of the last iterate change (scaled units, see
    /// `mpc/README.md`); for Clarabel its primal feasibility residual.
    pub residual: f64,
    /// Inputs, `u[k]` = u_k, N vectors of length nu.
    pub u: Vec<Vec<f64>>,
    /// States, `x[k]` = x_{k+1}, N vectors of length nx.
    pub x: Vec<Vec<f64>>,
    /// Riccati solves of the active-set polish that solved this env (π^n MPC with
    /// `polish_rounds`, then `iterations` is 0, or with `final_polish_rounds`, then `iterations`
    /// are ADMM's before the polish); 0 where the polish was off or did not solve it.
    #[serde(default)]
    pub polish_rounds: u32,
}

/// Solutions of a batch, as written by `mpcrl mpc solve`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolutionBatch {
    /// Which backend produced it (`"pimpc-f32"`, `"pimpc-f64"`, `"clarabel"`).
    pub solver: String,
    /// One per env, in batch order.
    pub solutions: Vec<EnvSolution>,
}

impl SolutionBatch {
    /// Serializes to pretty JSON (NaN values become `null`).
    pub fn to_json(&self) -> Result<String, MpcError> {
        serde_json::to_string_pretty(self).map_err(|error| MpcError::Json {
            context: "writing SolutionBatch".into(),
            error,
        })
    }

    /// Parses from JSON.
    pub fn from_json(text: &str) -> Result<Self, MpcError> {
        serde_json::from_str(text).map_err(|error| MpcError::Json {
            context: "reading SolutionBatch".into(),
            error,
        })
    }
}
