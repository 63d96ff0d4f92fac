//! mpcrl-mpc: linear time-varying MPC problems, the batched π^n MPC solver (ADMM), an exact
//! Clarabel reference and the centroidal MPC model/planner for bipeds and humanoids.
//!
//! See `mpc/README.md` for the API tour, the JSON formats and the design decisions.
//!
//! ```
//! use mpcrl_mpc::{CentroidalParams, CentroidalPlanner, CentroidalInput};
//! let params = CentroidalParams::themis();
//! let mut planner = CentroidalPlanner::new(params, 2).unwrap();
//! let inputs = vec![CentroidalInput::standing(&planner.params()); 2];
//! let plans = planner.plan(&inputs).unwrap();
//! assert_eq!(plans.len(), 2);
//! ```

// Lane loops index several `[T; LANES]` arrays in lockstep; the indexed form is what LLVM
// vectorises, so the iterator rewrite clippy suggests is not wanted here.
#![allow(clippy::needless_range_loop)]

pub mod bench;
pub mod centroidal;
mod error;
pub mod float;
pub mod io;
pub mod pimpc;
pub mod polish;
pub mod problem;
pub mod reference;
pub mod solution;

pub use centroidal::{
    CentroidalInput, CentroidalParams, CentroidalPlan, CentroidalPlanner, CentroidalWeights,
    FrictionConeMode, HandInput, LandingTarget, PlanSample,
};
pub use error::MpcError;
pub use float::Real;
pub use pimpc::{LANES, PiMpcSettings, PiMpcSolver, StepForm, WarmStart};
pub use problem::{
    ConeGroup, ConeKind, FrictionCones, MpcProblem, NO_BOUND, ProblemBatch, Weights,
};
pub use reference::{ClarabelSettings, solve_clarabel, solve_clarabel_batch};
pub use solution::{EnvSolution, SolutionBatch, SolveStatus};
