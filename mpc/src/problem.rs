//! The linear time-varying MPC problem in stage form, its validation and its JSON format.
//!
//! One [`MpcProblem`] is one env; a [`ProblemBatch`] is a list of problems sharing
//! `nx`, `nu` and `horizon_steps`. All matrices are row-major `Vec<f64>`.
//!
//! The problem (stages k = 0 … N−1, N = `horizon_steps`):
//!
//! ```text
//! min  Σ_{k=1}^{N-1} ½‖x_k − x_ref,k‖²_Q + ½‖x_N − x_ref,N‖²_Qf
//!    + Σ_{k=0}^{N-1} ½‖u_k − u_ref,k‖²_R + ½‖u_k − u_{k−1}‖²_Rrate,   u_{−1} = u_prev
//! s.t. x_{k+1} = A_k x_k + B_k u_k + e_k,  x_0 given,
//!      x_min,k+1 ≤ x_{k+1} ≤ x_max,k+1,  u_min,k ≤ u_k ≤ u_max,k,
//!      friction cones on selected input triples.
//! ```

use serde::{Deserialize, Serialize};

use crate::MpcError;

/// Bounds whose magnitude is at least this are treated as "no bound" (JSON has no ∞;
/// write `1e30`). In memory `f64::INFINITY` is accepted as well.
pub const NO_BOUND: f64 = 1e20;

/// Diagonal cost weights (all entries ≥ 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// Stage state weight diag(Q), length nx (applied to x_1 … x_{N−1}).
    pub q_diag: Vec<f64>,
    /// Terminal state weight diag(Q_f), length nx (applied to x_N).
    pub qf_diag: Vec<f64>,
    /// Input weight diag(R), length nu (applied to u_0 … u_{N−1}).
    pub r_diag: Vec<f64>,
    /// Input-rate weight diag(R_Δ), length nu (applied to u_k − u_{k−1}); must be > 0 for the
    /// π^n MPC solver, whose decision variable is the increment.
    pub r_rate_diag: Vec<f64>,
}

/// Shape of the friction cones of a problem.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConeKind {
    /// Linearised four-sided pyramid |f_x| ≤ μ f_z, |f_y| ≤ μ f_z.
    Pyramid,
    /// Exact second-order cone ‖(f_x, f_y)‖ ≤ μ f_z.
    SecondOrder,
}

/// One friction cone on the input triple (u[first_input], u[first_input+1], u[first_input+2])
/// = (f_x, f_y, f_z), applied at every stage.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConeGroup {
    /// Index of f_x in the input vector.
    pub first_input: usize,
    /// Friction coefficient μ ≥ 0.
    pub mu: f64,
}

/// Friction cones of a problem. The tangential box bounds of a cone group must contain
/// [−μ·f_z,max, μ·f_z,max] at every stage (so the box is implied by the cone and both solvers
/// solve the same problem); the f_z box bounds still apply.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionCones {
    /// Pyramid or second-order cone, for all groups of the problem.
    pub kind: ConeKind,
    /// The force triples.
    pub groups: Vec<ConeGroup>,
}

/// One env's MPC problem. See the module doc for the equations; the JSON format is the serde
/// form of this struct (documented in `mpc/README.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcProblem {
    /// State dimension.
    pub nx: usize,
    /// Input dimension.
    pub nu: usize,
    /// Horizon N (number of inputs u_0 … u_{N−1}).
    pub horizon_steps: usize,
    /// A_k, row-major nx×nx: either one matrix shared by all stages or N matrices.
    pub a: Vec<Vec<f64>>,
    /// B_k, row-major nx×nu, N matrices.
    pub b: Vec<Vec<f64>>,
    /// Affine term e_k, length nx: either one shared vector or N vectors.
    pub e: Vec<Vec<f64>>,
    /// Initial state x_0, length nx.
    pub x0: Vec<f64>,
    /// Previous applied input u_{−1}, length nu (enters the rate cost).
    pub u_prev: Vec<f64>,
    /// State references, N vectors: `x_ref[k]` is the reference of x_{k+1}.
    pub x_ref: Vec<Vec<f64>>,
    /// Input references, N vectors: `u_ref[k]` is the reference of u_k.
    pub u_ref: Vec<Vec<f64>>,
    /// Diagonal weights.
    pub weights: Weights,
    /// State bounds, empty (no state bounds) or N vectors: `x_min[k]` bounds x_{k+1}.
    #[serde(default)]
    pub x_min: Vec<Vec<f64>>,
    /// Upper state bounds, same layout as `x_min`.
    #[serde(default)]
    pub x_max: Vec<Vec<f64>>,
    /// Input lower bounds, N vectors: `u_min[k]` bounds u_k.
    pub u_min: Vec<Vec<f64>>,
    /// Input upper bounds, N vectors.
    pub u_max: Vec<Vec<f64>>,
    /// Optional friction cones on input triples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cones: Option<FrictionCones>,
}

/// A batch of problems with equal `nx`, `nu`, `horizon_steps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemBatch {
    /// One problem per env.
    pub problems: Vec<MpcProblem>,
}

fn check_len(
    env: usize,
    field: &'static str,
    stage: Option<usize>,
    v: &[f64],
    expected: usize,
) -> Result<(), MpcError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(MpcError::Dimension {
            env,
            field,
            stage,
            expected,
            got: v.len(),
        })
    }
}

fn check_stages(
    env: usize,
    field: &'static str,
    v: &[Vec<f64>],
    allowed: &[usize],
) -> Result<(), MpcError> {
    if allowed.contains(&v.len()) {
        Ok(())
    } else {
        Err(MpcError::Dimension {
            env,
            field,
            stage: None,
            expected: allowed.first().copied().unwrap_or(0),
            got: v.len(),
        })
    }
}

fn check_weights(
    env: usize,
    field: &'static str,
    w: &[f64],
    len: usize,
    strictly_positive: bool,
) -> Result<(), MpcError> {
    check_len(env, field, None, w, len)?;
    for (index, &v) in w.iter().enumerate() {
        // NaN passes here on purpose: non-finite data is a per-env solver status.
        let bad = if strictly_positive { v <= 0.0 } else { v < 0.0 };
        if bad {
            let want = if strictly_positive { "> 0" } else { ">= 0" };
            return Err(MpcError::Value {
                env,
                field,
                stage: None,
                index,
                reason: format!("expected {want}, got {v}"),
            });
        }
    }
    Ok(())
}

fn check_bounds(
    env: usize,
    lo_name: &'static str,
    lo: &[f64],
    hi: &[f64],
    stage: usize,
) -> Result<(), MpcError> {
    // a branch-free pass first (every problem of a batch is checked on each solve); the
    // index is looked for only when a pair is out of order
    if !lo.iter().zip(hi).fold(false, |bad, (l, h)| bad | (l > h)) {
        return Ok(());
    }
    for (index, (&l, &h)) in lo.iter().zip(hi).enumerate() {
        if l > h {
            return Err(MpcError::Value {
                env,
                field: lo_name,
                stage: Some(stage),
                index,
                reason: format!("lower bound {l} exceeds upper bound {h}"),
            });
        }
    }
    Ok(())
}

/// The exponent bits of an f64: all ones for ±∞ and NaN.
const F64_EXP_BITS: u64 = 0x7ff0_0000_0000_0000;

/// Whether no value of `v` is ±∞ or NaN. A branch-free pass over the bits (no early exit),
/// which the compiler turns into vector compares: the solver checks every problem of a
/// batch on each solve, and the element-wise `all(f64::is_finite)` took 12 % of a cold
/// one-iteration solve.
fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(0u64, |bad, x| {
        bad | u64::from(x.to_bits() & F64_EXP_BITS == F64_EXP_BITS)
    }) == 0
}

/// Whether no value of `v` is NaN (±∞ allowed), branch-free like [`all_finite`].
fn no_nan(v: &[f64]) -> bool {
    v.iter().fold(0u64, |bad, x| {
        bad | u64::from(x.to_bits() & !(1u64 << 63) > F64_EXP_BITS)
    }) == 0
}

impl MpcProblem {
    /// Whether `A` is shared by all stages (one matrix given).
    pub fn shared_a(&self) -> bool {
        self.a.len() == 1
    }

    /// A_k (row-major), shared or per stage. Empty slice if out of range.
    pub fn a_k(&self, k: usize) -> &[f64] {
        let idx = if self.shared_a() { 0 } else { k };
        self.a.get(idx).map(Vec::as_slice).unwrap_or(&[])
    }

    /// e_k, shared or per stage. Empty slice if out of range.
    pub fn e_k(&self, k: usize) -> &[f64] {
        let idx = if self.e.len() == 1 { 0 } else { k };
        self.e.get(idx).map(Vec::as_slice).unwrap_or(&[])
    }

    /// Validates dimensions and value relations; `env` is used in error messages.
    ///
    /// Checks lengths of every field, weights ≥ 0 (`r_rate_diag` > 0), bounds ordered, cone
    /// groups inside the input vector, non-overlapping, μ ≥ 0 and tangential boxes implied by
    /// the cone. Non-finite numbers in data fields are *not* rejected: the solvers report
    /// [`crate::SolveStatus::NumericalError`] for that env.
    pub fn validate(&self, env: usize) -> Result<(), MpcError> {
        let (nx, nu, n) = (self.nx, self.nu, self.horizon_steps);
        for (field, v) in [("nx", nx), ("nu", nu), ("horizon_steps", n)] {
            if v == 0 {
                return Err(MpcError::Value {
                    env,
                    field,
                    stage: None,
                    index: 0,
                    reason: "expected >= 1, got 0".into(),
                });
            }
        }
        let shared_or_all = [1, n];
        check_stages(env, "a", &self.a, &shared_or_all)?;
        for (k, m) in self.a.iter().enumerate() {
            check_len(env, "a", Some(k), m, nx * nx)?;
        }
        check_stages(env, "b", &self.b, &[n])?;
        for (k, m) in self.b.iter().enumerate() {
            check_len(env, "b", Some(k), m, nx * nu)?;
        }
        check_stages(env, "e", &self.e, &shared_or_all)?;
        for (k, m) in self.e.iter().enumerate() {
            check_len(env, "e", Some(k), m, nx)?;
        }
        check_len(env, "x0", None, &self.x0, nx)?;
        check_len(env, "u_prev", None, &self.u_prev, nu)?;
        check_stages(env, "x_ref", &self.x_ref, &[n])?;
        for (k, v) in self.x_ref.iter().enumerate() {
            check_len(env, "x_ref", Some(k), v, nx)?;
        }
        check_stages(env, "u_ref", &self.u_ref, &[n])?;
        for (k, v) in self.u_ref.iter().enumerate() {
            check_len(env, "u_ref", Some(k), v, nu)?;
        }
        check_weights(env, "weights.q_diag", &self.weights.q_diag, nx, false)?;
        check_weights(env, "weights.qf_diag", &self.weights.qf_diag, nx, false)?;
        check_weights(env, "weights.r_diag", &self.weights.r_diag, nu, false)?;
        check_weights(
            env,
            "weights.r_rate_diag",
            &self.weights.r_rate_diag,
            nu,
            true,
        )?;
        check_stages(env, "x_min", &self.x_min, &[0, n])?;
        check_stages(env, "x_max", &self.x_max, &[self.x_min.len()])?;
        for (k, (lo, hi)) in self.x_min.iter().zip(&self.x_max).enumerate() {
            check_len(env, "x_min", Some(k), lo, nx)?;
            check_len(env, "x_max", Some(k), hi, nx)?;
            check_bounds(env, "x_min", lo, hi, k)?;
        }
        check_stages(env, "u_min", &self.u_min, &[n])?;
        check_stages(env, "u_max", &self.u_max, &[n])?;
        for (k, (lo, hi)) in self.u_min.iter().zip(&self.u_max).enumerate() {
            check_len(env, "u_min", Some(k), lo, nu)?;
            check_len(env, "u_max", Some(k), hi, nu)?;
            check_bounds(env, "u_min", lo, hi, k)?;
        }
        if let Some(cones) = &self.cones {
            let mut used = vec![false; nu];
            for (gi, g) in cones.groups.iter().enumerate() {
                if g.first_input + 3 > nu {
                    return Err(MpcError::Value {
                        env,
                        field: "cones.groups.first_input",
                        stage: None,
                        index: gi,
                        reason: format!(
                            "triple starting at {} must fit in nu = {nu}",
                            g.first_input
                        ),
                    });
                }
                if g.mu < 0.0 || g.mu.is_nan() || g.mu.is_infinite() {
                    return Err(MpcError::Value {
                        env,
                        field: "cones.groups.mu",
                        stage: None,
                        index: gi,
                        reason: format!("expected finite mu >= 0, got {}", g.mu),
                    });
                }
                for j in g.first_input..g.first_input + 3 {
                    if let Some(slot) = used.get_mut(j) {
                        if *slot {
                            return Err(MpcError::Value {
                                env,
                                field: "cones.groups.first_input",
                                stage: None,
                                index: gi,
                                reason: format!("input {j} is already in another cone group"),
                            });
                        }
                        *slot = true;
                    }
                }
                for (k, (lo, hi)) in self.u_min.iter().zip(&self.u_max).enumerate() {
                    let fz_max = hi.get(g.first_input + 2).copied().unwrap_or(f64::INFINITY);
                    let need = g.mu * fz_max.max(0.0);
                    for t in 0..2 {
                        let (l, h) = (
                            lo.get(g.first_input + t)
                                .copied()
                                .unwrap_or(f64::NEG_INFINITY),
                            hi.get(g.first_input + t).copied().unwrap_or(f64::INFINITY),
                        );
                        let implied = |b: f64, target: f64, upper: bool| {
                            b.abs() >= NO_BOUND || if upper { b >= target } else { b <= -target }
                        };
                        if !(implied(l, need, false) && implied(h, need, true)) {
                            return Err(MpcError::Value {
                                env,
                                field: "u_min/u_max (cone tangential bounds)",
                                stage: Some(k),
                                index: g.first_input + t,
                                reason: format!(
                                    "bounds [{l}, {h}] must contain [-mu*fz_max, mu*fz_max] = [{}, {need}] so the cone implies them",
                                    -need
                                ),
                            });
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// True if every data value (matrices, vectors, weights) is finite and no bound is NaN.
    pub fn is_finite(&self) -> bool {
        let fin = |vs: &[Vec<f64>]| vs.iter().all(|v| all_finite(v));
        let not_nan = |vs: &[Vec<f64>]| vs.iter().all(|v| no_nan(v));
        let w = &self.weights;
        fin(&self.a)
            && fin(&self.b)
            && fin(&self.e)
            && all_finite(&self.x0)
            && all_finite(&self.u_prev)
            && fin(&self.x_ref)
            && fin(&self.u_ref)
            && [&w.q_diag, &w.qf_diag, &w.r_diag, &w.r_rate_diag]
                .iter()
                .all(|v| all_finite(v))
            && not_nan(&self.x_min)
            && not_nan(&self.x_max)
            && not_nan(&self.u_min)
            && not_nan(&self.u_max)
    }

    /// Parses one problem from JSON and validates it.
    pub fn from_json(text: &str) -> Result<Self, MpcError> {
        let p: Self = serde_json::from_str(text).map_err(|error| MpcError::Json {
            context: "reading MpcProblem".into(),
            error,
        })?;
        p.validate(0)?;
        Ok(p)
    }

    /// Serializes to pretty JSON.
    pub fn to_json(&self) -> Result<String, MpcError> {
        serde_json::to_string_pretty(self).map_err(|error| MpcError::Json {
            context: "writing MpcProblem".into(),
            error,
        })
    }
}

impl ProblemBatch {
    /// Builds a batch and validates it.
    pub fn new(problems: Vec<MpcProblem>) -> Result<Self, MpcError> {
        let batch = Self { problems };
        batch.validate()?;
        Ok(batch)
    }

    /// Validates every problem and that all share `nx`, `nu`, `horizon_steps`.
    pub fn validate(&self) -> Result<(), MpcError> {
        validate_slice(&self.problems)
    }

    /// Number of envs.
    pub fn len(&self) -> usize {
        self.problems.len()
    }

    /// True if the batch has no problems.
    pub fn is_empty(&self) -> bool {
        self.problems.is_empty()
    }

    /// Parses a batch from JSON and validates it.
    pub fn from_json(text: &str) -> Result<Self, MpcError> {
        let b: Self = serde_json::from_str(text).map_err(|error| MpcError::Json {
            context: "reading ProblemBatch".into(),
            error,
        })?;
        b.validate()?;
        Ok(b)
    }

    /// Serializes to pretty JSON.
    pub fn to_json(&self) -> Result<String, MpcError> {
        serde_json::to_string_pretty(self).map_err(|error| MpcError::Json {
            context: "writing ProblemBatch".into(),
            error,
        })
    }
}

/// Validates a slice of problems as one batch (shared dims).
pub fn validate_slice(problems: &[MpcProblem]) -> Result<(), MpcError> {
    let Some(first) = problems.first() else {
        return Ok(());
    };
    let check = |env: usize, p: &MpcProblem| -> Result<(), MpcError> {
        for (field, expected, got) in [
            ("nx", first.nx, p.nx),
            ("nu", first.nu, p.nu),
            ("horizon_steps", first.horizon_steps, p.horizon_steps),
        ] {
            if expected != got {
                return Err(MpcError::BatchMismatch {
                    env,
                    field,
                    expected,
                    got,
                });
            }
        }
        p.validate(env)
    };
    // in parallel; the error reported is the first env's, as in a sequential pass
    use rayon::prelude::*;
    match problems
        .par_iter()
        .enumerate()
        .filter_map(|(env, p)| check(env, p).err())
        .find_first(|_| true)
    {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::{all_finite, no_nan};

    /// The bit tests agree with `f64::is_finite` / `f64::is_nan` on the special values and on
    /// pseudo-random bit patterns (every exponent, both signs, quiet and signalling NaNs).
    #[test]
    fn bit_checks_agree_with_the_float_predicates() {
        let mut values = vec![
            0.0,
            -0.0,
            1.0,
            -1.5e300,
            f64::MIN_POSITIVE,
            f64::MIN_POSITIVE / 4.0,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(0xfff8_0000_0000_0000),
            f64::from_bits(0x7fef_ffff_ffff_ffff),
        ];
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..4000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            values.push(f64::from_bits(state));
        }
        for (i, &x) in values.iter().enumerate() {
            assert_eq!(all_finite(&[x]), x.is_finite(), "value {i}: {x:e}");
            assert_eq!(no_nan(&[x]), !x.is_nan(), "value {i}: {x:e}");
            // inside a longer slice, at every position of a vector's width
            for pos in 0..9 {
                let mut v = vec![1.0; 9];
                v[pos] = x;
                assert_eq!(all_finite(&v), x.is_finite());
                assert_eq!(no_nan(&v), !x.is_nan());
            }
        }
        assert!(all_finite(&[]) && no_nan(&[]));
        assert!(no_nan(&[f64::INFINITY, f64::NEG_INFINITY]));
    }
}
