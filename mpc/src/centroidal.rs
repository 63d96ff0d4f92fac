//! Centroidal MPC model (spec `seed0-mpcrl.md` §1) and the batched planner the RL env calls.
//!
//! State ξ = [c; l; k] ∈ ℝ⁹ (CoM position m, linear momentum kg·m/s, angular momentum about the
//! CoM kg·m²/s, world frame). Inputs per stage: left-foot wrench [f; τ], right-foot wrench
//! (12 inputs), optionally left/right hand forces (18 inputs). Foot index 0 = left, 1 = right.
//!
//! Discrete model (dt = `dt_secs`, forces constant over a step, lever arm frozen at the CoM
//! reference c̄_k): ξ_{k+1} = A ξ_k + B_k u_k + e with
//! A = [[I, dt/m I, 0], [0, I, 0], [0, 0, I]], e = [dt²/2 g + dt²/(2m) F_ext; m dt g + dt F_ext; 0],
//! B_k = [dt²/(2m) E_f; dt E_f; dt E_τ], E_f = [σ_L I, 0, σ_R I, 0 (, s_LH I, s_RH I)],
//! E_τ = [σ_L S(r_L − c̄_k), σ_L I, σ_R S(r_R − c̄_k), σ_R I (, s_LH S(r_LH − c̄_k), s_RH S(r_RH − c̄_k))].

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::MpcError;
use crate::pimpc::{PiMpcSettings, PiMpcSolver, WarmStart};
use crate::problem::{ConeGroup, ConeKind, FrictionCones, MpcProblem, Weights};
use crate::solution::SolveStatus;

/// State dimension of the centroidal model.
pub const NX: usize = 9;

/// How contact forces are constrained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrictionConeMode {
    /// Independent world-frame boxes per component (the released MPC-RL default, spec §1.4b);
    /// friction is not coupled to f_z.
    #[default]
    Box,
    /// Boxes plus the linear pyramid |f_x|, |f_y| ≤ μ f_z per foot (world frame).
    Pyramid,
    /// Boxes plus the exact cone ‖(f_x, f_y)‖ ≤ μ f_z per foot (world frame).
    SecondOrderCone,
}

/// Cost weights (spec §1.5). All diagonal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CentroidalWeights {
    /// CoM position weight Q_c (default 100, 100, 200).
    pub q_com: [f64; 3],
    /// Linear momentum weight Q_l (default 10, 10, 20).
    pub q_lin_mom: [f64; 3],
    /// Angular momentum weight Q_k (default 50, 50, 50).
    pub q_ang_mom: [f64; 3],
    /// Terminal weight Q_f = `terminal_scale` · Q (default 10).
    pub terminal_scale: f64,
    /// Weight on foot forces (default 1e-4).
    pub r_force: f64,
    /// Weight on foot moments (default 1e-4).
    pub r_moment: f64,
    /// Weight on hand forces (default 1e-4).
    pub r_hand_force: f64,
    /// Input-rate weight R_Δ on every input (default 1e-3).
    pub r_rate: f64,
}

impl Default for CentroidalWeights {
    fn default() -> Self {
        Self {
            q_com: [100.0, 100.0, 200.0],
            q_lin_mom: [10.0, 10.0, 20.0],
            q_ang_mom: [50.0, 50.0, 50.0],
            terminal_scale: 10.0,
            r_force: 1e-4,
            r_moment: 1e-4,
            r_hand_force: 1e-4,
            r_rate: 1e-3,
        }
    }
}

/// Parameters of the centroidal MPC. Defaults ([`CentroidalParams::themis`]) are the spec's
/// §1 values for the 37 kg Themis-class humanoid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CentroidalParams {
    /// Model mass (default 37.0 kg).
    pub mass_kg: f64,
    /// Constant centroidal inertia, used for the angular-momentum reference k_ref,z = I_zz ω
    /// (default [[6.153, 0, 0.338], [0, 6.181, 0], [0.338, 0, 0.849]] kg·m²).
    pub inertia_kgm2: [[f64; 3]; 3],
    /// Gravity magnitude along world −z (default 9.81 m/s²).
    pub gravity_mps2: f64,
    /// MPC step (default 0.07 s).
    pub dt_secs: f64,
    /// Horizon N (default 10).
    pub horizon_steps: usize,
    /// Gait period T (default 0.9 s).
    pub gait_period_secs: f64,
    /// Duty factor (default 0.5: strict alternating single support).
    pub duty_factor: f64,
    /// Lateral hip offset of the Raibert foothold (default 0.15 m, the task value).
    pub hip_offset_m: f64,
    /// CoM height reference and linearisation height (default 1.17 m).
    pub nominal_com_height_m: f64,
    /// Foot friction coefficient μ (default 0.6).
    pub mu: f64,
    /// Maximum normal foot force F (default 800 N).
    pub fz_max_n: f64,
    /// Lateral CoP half-width y_h: |τ_x| ≤ y_h F (default 0.04 m).
    pub cop_lateral_m: f64,
    /// Toe length x_toe: τ_y ≤ x_toe F (default 0.12 m).
    pub cop_toe_m: f64,
    /// Heel length x_heel: τ_y ≥ −x_heel F (default 0.06 m).
    pub cop_heel_m: f64,
    /// Yaw friction coefficient μ_z: |τ_z| ≤ μ_z F (default 0.1 m).
    pub mu_yaw_m: f64,
    /// Add the two hand forces (18 inputs) for loco-manipulation (default false). With hands,
    /// `solver.input_step = "low_rank"` makes the Δu step cheaper at long horizons
    /// (`mpc/README.md`, design decision 16).
    pub with_hands: bool,
    /// Maximum push force along world x of a hand in contact (default 300 N).
    pub hand_force_max_n: f64,
    /// Hand friction coefficient μ_h: |f_y|, |f_z| ≤ μ_h F_h (default 0.6).
    pub mu_hand: f64,
    /// Friction-cone mode (default box).
    pub friction_cone: FrictionConeMode,
    /// Cost weights.
    pub weights: CentroidalWeights,
    /// π^n MPC settings (default: 200 iterations, eps 2.5e-2, ρ = 3, input_scale = 0.05 — the
    /// measured best at 200 iterations on centroidal QPs; the reference uses ρ = 1, scale 1).
    pub solver: PiMpcSettings,
    /// Warm start each solve from the env's previous solution shifted by one stage (default true).
    pub warm_start: bool,
    /// Plan the whole horizon in double support when the command speed
    /// s_cmd = ‖v_xy‖ + |ω_z| is at most [`STANDING_COMMAND_SPEED`] (default true). With false,
    /// the released code's schedule: the clock keeps alternating single support over the
    /// horizon even for a standing command (spec §8.1 item 11), so a standing robot is planned
    /// on one foot and the `mpc_grf` landmark rewards a force the robot does not need.
    pub double_support_when_standing: bool,
}

/// Command speed s_cmd = ‖v_xy‖ + |ω_z| (m/s + rad/s) at or below which a command counts as
/// standing: the gait clock's threshold (spec §1.7).
pub const STANDING_COMMAND_SPEED: f32 = 0.1;

impl Default for CentroidalParams {
    fn default() -> Self {
        Self::themis()
    }
}

impl CentroidalParams {
    /// The 37 kg Themis-class humanoid (spec §1 values).
    pub fn themis() -> Self {
        Self {
            mass_kg: 37.0,
            inertia_kgm2: [[6.153, 0.0, 0.338], [0.0, 6.181, 0.0], [0.338, 0.0, 0.849]],
            gravity_mps2: 9.81,
            dt_secs: 0.07,
            horizon_steps: 10,
            gait_period_secs: 0.9,
            duty_factor: 0.5,
            hip_offset_m: 0.15,
            nominal_com_height_m: 1.17,
            mu: 0.6,
            fz_max_n: 800.0,
            cop_lateral_m: 0.04,
            cop_toe_m: 0.12,
            cop_heel_m: 0.06,
            mu_yaw_m: 0.1,
            with_hands: false,
            hand_force_max_n: 300.0,
            mu_hand: 0.6,
            friction_cone: FrictionConeMode::Box,
            weights: CentroidalWeights::default(),
            solver: PiMpcSettings {
                rho: 3.0,
                input_scale: 0.05,
                eps: 2.5e-2,
                ..PiMpcSettings::default()
            },
            warm_start: true,
            double_support_when_standing: true,
        }
    }

    /// A compact 30 kg biped (CoM 0.80 m, hip offset 0.10 m, F = 650 N, inertia scaled from
    /// Themis by mass and height²; not measured from a model).
    pub fn compact_biped() -> Self {
        Self {
            mass_kg: 30.0,
            inertia_kgm2: [[2.2, 0.0, 0.0], [0.0, 2.2, 0.0], [0.0, 0.0, 0.45]],
            nominal_com_height_m: 0.80,
            hip_offset_m: 0.10,
            gait_period_secs: 0.7,
            fz_max_n: 650.0,
            cop_toe_m: 0.09,
            cop_heel_m: 0.05,
            cop_lateral_m: 0.03,
            ..Self::themis()
        }
    }

    /// Number of inputs (12, or 18 with hands).
    pub fn nu(&self) -> usize {
        if self.with_hands { 18 } else { 12 }
    }

    /// Checks ranges; errors name the field.
    pub fn validate(&self) -> Result<(), MpcError> {
        let pos = |field: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(MpcError::Config {
                    field,
                    reason: format!("expected finite > 0, got {v}"),
                })
            }
        };
        let nonneg = |field: &'static str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(MpcError::Config {
                    field,
                    reason: format!("expected finite >= 0, got {v}"),
                })
            }
        };
        pos("mass_kg", self.mass_kg)?;
        pos("dt_secs", self.dt_secs)?;
        pos("gait_period_secs", self.gait_period_secs)?;
        nonneg("gravity_mps2", self.gravity_mps2)?;
        nonneg("hip_offset_m", self.hip_offset_m)?;
        nonneg("nominal_com_height_m", self.nominal_com_height_m)?;
        nonneg("mu", self.mu)?;
        pos("fz_max_n", self.fz_max_n)?;
        nonneg("cop_lateral_m", self.cop_lateral_m)?;
        nonneg("cop_toe_m", self.cop_toe_m)?;
        nonneg("cop_heel_m", self.cop_heel_m)?;
        nonneg("mu_yaw_m", self.mu_yaw_m)?;
        nonneg("hand_force_max_n", self.hand_force_max_n)?;
        nonneg("mu_hand", self.mu_hand)?;
        if !(self.duty_factor > 0.0 && self.duty_factor < 1.0) {
            return Err(MpcError::Config {
                field: "duty_factor",
                reason: format!("expected in (0, 1), got {}", self.duty_factor),
            });
        }
        if self.horizon_steps == 0 {
            return Err(MpcError::Config {
                field: "horizon_steps",
                reason: "expected >= 1, got 0".into(),
            });
        }
        let w = &self.weights;
        for (field, vs) in [
            ("weights.q_com", w.q_com),
            ("weights.q_lin_mom", w.q_lin_mom),
            ("weights.q_ang_mom", w.q_ang_mom),
        ] {
            for v in vs {
                nonneg(field, v)?;
            }
        }
        nonneg("weights.terminal_scale", w.terminal_scale)?;
        nonneg("weights.r_force", w.r_force)?;
        nonneg("weights.r_moment", w.r_moment)?;
        nonneg("weights.r_hand_force", w.r_hand_force)?;
        pos("weights.r_rate", w.r_rate)?;
        for row in self.inertia_kgm2 {
            for v in row {
                if !v.is_finite() {
                    return Err(MpcError::Config {
                        field: "inertia_kgm2",
                        reason: format!("expected finite, got {v}"),
                    });
                }
            }
        }
        self.solver.validate()
    }
}

/// One hand for the 18-input model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct HandInput {
    /// Hand contact-site position, world frame (m).
    pub pos_world_m: [f32; 3],
    /// Hand touches the object (force allowed over the whole horizon).
    pub in_contact: bool,
}

/// Per-env measurement and command handed to the planner (world frame, SI, f32).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CentroidalInput {
    /// CoM (or root) position c₀ (m).
    pub com_world_m: [f32; 3],
    /// Linear momentum l₀ = m v (kg·m/s).
    pub lin_mom_world_kgmps: [f32; 3],
    /// Angular momentum k₀ (kg·m²/s).
    pub ang_mom_world_kgm2ps: [f32; 3],
    /// Base yaw ψ (rad).
    pub base_yaw_rad: f32,
    /// Foot contact-point positions [left, right] (m).
    pub foot_pos_world_m: [[f32; 3]; 2],
    /// Foot orientations [left, right] as unit quaternions (w, x, y, z). Carried for the
    /// foot-frame polytope; the box and cone modes here work in the world frame (flat ground).
    pub foot_quat_world_wxyz: [[f32; 4]; 2],
    /// Body-frame command (v_x m/s, v_y m/s, ω_z rad/s).
    pub command_body: [f32; 3],
    /// Gait phase φ (rad).
    pub gait_phase_rad: f32,
    /// Hands [left, right], used only when `with_hands`.
    pub hands: [HandInput; 2],
    /// Constant external force on the robot over the horizon (N), e.g. estimated box resistance.
    pub external_force_world_n: [f32; 3],
}

impl CentroidalInput {
    /// Standing still at the origin: CoM at the nominal height, feet at ±`hip_offset_m`.
    pub fn standing(params: &CentroidalParams) -> Self {
        let h = params.hip_offset_m as f32;
        Self {
            com_world_m: [0.0, 0.0, params.nominal_com_height_m as f32],
            lin_mom_world_kgmps: [0.0; 3],
            ang_mom_world_kgm2ps: [0.0; 3],
            base_yaw_rad: 0.0,
            foot_pos_world_m: [[0.0, h, 0.0], [0.0, -h, 0.0]],
            foot_quat_world_wxyz: [[1.0, 0.0, 0.0, 0.0]; 2],
            command_body: [0.0; 3],
            gait_phase_rad: 0.0,
            hands: [HandInput::default(); 2],
            external_force_world_n: [0.0; 3],
        }
    }
}

/// A foot's first touchdown inside the horizon.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandingTarget {
    /// Foothold (m, world).
    pub pos_world_m: [f32; 3],
    /// Stage of the touchdown (1 … N−1).
    pub stage: usize,
}

/// Contact schedule, footholds and references of one env (the non-solver part of a plan).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ContactPlan {
    /// Stance flags [left, right] for stages 0 … N−1.
    pub stance: Vec<[bool; 2]>,
    /// Foot contact point [left, right] for stages 0 … N−1 (m, world).
    pub footholds_world_m: Vec<[[f32; 3]; 2]>,
    /// First touchdown per foot, `None` when there is none in the horizon.
    pub landing_targets: [Option<LandingTarget>; 2],
    /// State references ξ_ref,1 … ξ_ref,N.
    pub state_refs: Vec<[f32; NX]>,
}

/// The planner's result for one env.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CentroidalPlan {
    /// MPC step (s).
    pub dt_secs: f32,
    /// Predicted states x̂₁ … x̂_N: [c (m), l (kg·m/s), k (kg·m²/s)].
    pub states: Vec<[f32; NX]>,
    /// Foot wrenches u₀ … u_{N−1}: [left, right] × [f_x, f_y, f_z (N), τ_x, τ_y, τ_z (N·m)].
    pub foot_wrenches: Vec<[[f32; 6]; 2]>,
    /// Hand forces u₀ … u_{N−1} [left, right] (N); zeros without hands.
    pub hand_forces: Vec<[[f32; 3]; 2]>,
    /// Schedule, footholds, landing targets and references used.
    pub contact: ContactPlan,
    /// Solver status.
    pub status: SolveStatus,
    /// ADMM iterations.
    pub iterations: u32,
    /// Final residual (scaled units).
    pub residual: f32,
}

/// A plan read at a time τ after its solve.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct PlanSample {
    /// CoM position (m).
    pub com_world_m: [f32; 3],
    /// Linear momentum (kg·m/s).
    pub lin_mom_world_kgmps: [f32; 3],
    /// Angular momentum (kg·m²/s).
    pub ang_mom_world_kgm2ps: [f32; 3],
    /// Angular-momentum rate, forward differences of the plan (kg·m²/s²).
    pub ang_mom_rate_world_kgm2ps2: [f32; 3],
}

impl CentroidalPlan {
    /// Linear interpolation of the predicted states at fractional index τ/dt over
    /// x̂₁ … x̂_N, clamped to [0, N−2] (as the reference implementation reads its plan, so the
    /// sample leads real time by one MPC step). Returns `None` for an empty plan.
    pub fn sample(&self, tau_secs: f32) -> Option<PlanSample> {
        let n = self.states.len();
        let first = self.states.first()?;
        let dt = if self.dt_secs > 0.0 {
            self.dt_secs
        } else {
            1.0
        };
        let kdot = |i: usize| -> [f32; 3] {
            let (a, b) = if n < 2 {
                return [0.0; 3];
            } else if i + 1 < n {
                (i, i + 1)
            } else {
                (n - 2, n - 1)
            };
            let (Some(xa), Some(xb)) = (self.states.get(a), self.states.get(b)) else {
                return [0.0; 3];
            };
            [
                (xb[6] - xa[6]) / dt,
                (xb[7] - xa[7]) / dt,
                (xb[8] - xa[8]) / dt,
            ]
        };
        let (i, frac) = if n < 2 {
            (0, 0.0)
        } else {
            let f = (tau_secs / dt).clamp(0.0, (n - 2) as f32);
            let f = if f.is_finite() { f } else { 0.0 };
            let i = (f.floor() as usize).min(n - 2);
            (i, f - i as f32)
        };
        let xa = self.states.get(i).unwrap_or(first);
        let xb = self.states.get(i + 1).unwrap_or(xa);
        let lerp = |j: usize| xa[j] + frac * (xb[j] - xa[j]);
        let (ka, kb) = (kdot(i), kdot(i + 1));
        Some(PlanSample {
            com_world_m: [lerp(0), lerp(1), lerp(2)],
            lin_mom_world_kgmps: [lerp(3), lerp(4), lerp(5)],
            ang_mom_world_kgm2ps: [lerp(6), lerp(7), lerp(8)],
            ang_mom_rate_world_kgm2ps2: [
                ka[0] + frac * (kb[0] - ka[0]),
                ka[1] + frac * (kb[1] - ka[1]),
                ka[2] + frac * (kb[2] - ka[2]),
            ],
        })
    }

    /// First planned foot wrenches u₀ (the GRF reference held until the next solve).
    pub fn first_foot_wrenches(&self) -> Option<[[f32; 6]; 2]> {
        self.foot_wrenches.first().copied()
    }
}

fn skew(r: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]]
}

fn f64x3(v: [f32; 3]) -> [f64; 3] {
    [v[0] as f64, v[1] as f64, v[2] as f64]
}

/// Builds the MPC problem of one env: reference from the command, gait schedule, Raibert
/// footholds, B_k, gated bounds, weights. `u_prev` (length nu) is the previous applied input.
pub fn build_centroidal_problem(
    params: &CentroidalParams,
    input: &CentroidalInput,
    u_prev: &[f64],
) -> (MpcProblem, ContactPlan) {
    let n = params.horizon_steps;
    let nu = params.nu();
    let dt = params.dt_secs;
    let m = params.mass_kg;
    let g = -params.gravity_mps2;
    let c0 = f64x3(input.com_world_m);
    let [vxb, vyb, wz] = f64x3(input.command_body);
    let psi = input.base_yaw_rad as f64;
    let yaw = |k: usize| psi + wz * dt * k as f64;
    let vel = |k: usize| {
        let (s, c) = yaw(k).sin_cos();
        [c * vxb - s * vyb, s * vxb + c * vyb]
    };
    // reference CoM xy for stages 0..=N
    let mut cref = vec![[c0[0], c0[1]]; n + 1];
    for k in 1..=n {
        let v = vel(k - 1);
        let p = cref.get(k - 1).copied().unwrap_or([c0[0], c0[1]]);
        if let Some(slot) = cref.get_mut(k) {
            *slot = [p[0] + v[0] * dt, p[1] + v[1] * dt];
        }
    }
    let z0 = params.nominal_com_height_m;
    let kz_ref = params.inertia_kgm2[2][2] * wz;
    let mut x_ref = Vec::with_capacity(n);
    let mut state_refs = Vec::with_capacity(n);
    for k in 1..=n {
        let c = cref.get(k).copied().unwrap_or([c0[0], c0[1]]);
        let v = vel(k);
        let r = vec![c[0], c[1], z0, m * v[0], m * v[1], 0.0, 0.0, 0.0, kz_ref];
        let mut rf = [0.0f32; NX];
        for (d, s) in rf.iter_mut().zip(&r) {
            *d = *s as f32;
        }
        state_refs.push(rf);
        x_ref.push(r);
    }
    // schedule
    // Evaluated in f32 like the reference implementation: at φ = 0, sin(φ + π) = −8.7e-8 < 0,
    // so a standing robot (φ decays to 0) keeps its left foot in stance.
    let omega_gait = (2.0 * std::f64::consts::PI / params.gait_period_secs) as f32;
    let theta = (std::f64::consts::PI * params.duty_factor).cos() as f32;
    let phi = input.gait_phase_rad;
    let dt32 = dt as f32;
    let cmd = input.command_body;
    let standing = params.double_support_when_standing
        && cmd[0].hypot(cmd[1]) + cmd[2].abs() <= STANDING_COMMAND_SPEED;
    let stance: Vec<[bool; 2]> = (0..n)
        .map(|k| {
            if standing {
                return [true, true];
            }
            let pk = phi + omega_gait * dt32 * k as f32;
            [(pk + std::f32::consts::PI).sin() < theta, pk.sin() < theta]
        })
        .collect();
    // footholds
    let mut arc = [c0[0], c0[1]];
    let mut foot = [
        f64x3(input.foot_pos_world_m[0]),
        f64x3(input.foot_pos_world_m[1]),
    ];
    let mut footholds = Vec::with_capacity(n);
    let mut landing: [Option<LandingTarget>; 2] = [None, None];
    let stance_time = params.duty_factor * params.gait_period_secs;
    for k in 0..n {
        let v = vel(k);
        arc = [arc[0] + v[0] * dt, arc[1] + v[1] * dt];
        if k >= 1 {
            for (f, side) in [(0usize, 1.0f64), (1, -1.0)] {
                let now = stance.get(k).map(|s| s[f]).unwrap_or(false);
                let before = stance.get(k - 1).map(|s| s[f]).unwrap_or(true);
                if now && !before {
                    let (s, c) = yaw(k).sin_cos();
                    let z = (input.foot_pos_world_m[f][2] as f64).max(0.0);
                    let p = [
                        arc[0] + v[0] * stance_time / 2.0 + side * params.hip_offset_m * (-s),
                        arc[1] + v[1] * stance_time / 2.0 + side * params.hip_offset_m * c,
                        z,
                    ];
                    foot[f] = p;
                    if landing[f].is_none() {
                        landing[f] = Some(LandingTarget {
                            pos_world_m: [p[0] as f32, p[1] as f32, p[2] as f32],
                            stage: k,
                        });
                    }
                }
            }
        }
        footholds.push([
            [foot[0][0] as f32, foot[0][1] as f32, foot[0][2] as f32],
            [foot[1][0] as f32, foot[1][1] as f32, foot[1][2] as f32],
        ]);
    }
    // dynamics
    let mut a = vec![0.0; NX * NX];
    for i in 0..NX {
        a[i * NX + i] = 1.0;
    }
    for i in 0..3 {
        a[i * NX + 3 + i] = dt / m;
    }
    let fe = f64x3(input.external_force_world_n);
    let e = vec![
        dt * dt / (2.0 * m) * fe[0],
        dt * dt / (2.0 * m) * fe[1],
        dt * dt / 2.0 * g + dt * dt / (2.0 * m) * fe[2],
        dt * fe[0],
        dt * fe[1],
        m * dt * g + dt * fe[2],
        0.0,
        0.0,
        0.0,
    ];
    let hands = [
        f64x3(input.hands[0].pos_world_m),
        f64x3(input.hands[1].pos_world_m),
    ];
    let hand_on = [input.hands[0].in_contact, input.hands[1].in_contact];
    let mut b = Vec::with_capacity(n);
    for k in 0..n {
        let cb = cref.get(k).copied().unwrap_or([c0[0], c0[1]]);
        let cbar = [cb[0], cb[1], z0];
        let mut bk = vec![0.0; NX * nu];
        let put_force = |bk: &mut Vec<f64>, col: usize, r: [f64; 3]| {
            let s = skew([r[0] - cbar[0], r[1] - cbar[1], r[2] - cbar[2]]);
            for i in 0..3 {
                bk[i * nu + col + i] = dt * dt / (2.0 * m);
                bk[(3 + i) * nu + col + i] = dt;
                for j in 0..3 {
                    bk[(6 + i) * nu + col + j] = dt * s[i][j];
                }
            }
        };
        let st = stance.get(k).copied().unwrap_or([false; 2]);
        let fh = footholds.get(k).copied().unwrap_or([[0.0; 3]; 2]);
        for f in 0..2 {
            if st[f] {
                put_force(&mut bk, 6 * f, f64x3(fh[f]));
                for i in 0..3 {
                    bk[(6 + i) * nu + 6 * f + 3 + i] = dt;
                }
            }
        }
        if params.with_hands {
            for h in 0..2 {
                if hand_on[h] {
                    put_force(&mut bk, 12 + 3 * h, hands[h]);
                }
            }
        }
        b.push(bk);
    }
    // bounds
    let fmax = params.fz_max_n;
    let mut u_min = Vec::with_capacity(n);
    let mut u_max = Vec::with_capacity(n);
    for k in 0..n {
        let st = stance.get(k).copied().unwrap_or([false; 2]);
        let mut lo = vec![0.0; nu];
        let mut hi = vec![0.0; nu];
        for f in 0..2 {
            if st[f] {
                let o = 6 * f;
                let lim = [
                    (-params.mu * fmax, params.mu * fmax),
                    (-params.mu * fmax, params.mu * fmax),
                    (0.0, fmax),
                    (-params.cop_lateral_m * fmax, params.cop_lateral_m * fmax),
                    (-params.cop_heel_m * fmax, params.cop_toe_m * fmax),
                    (-params.mu_yaw_m * fmax, params.mu_yaw_m * fmax),
                ];
                for (j, (l, h)) in lim.iter().enumerate() {
                    lo[o + j] = *l;
                    hi[o + j] = *h;
                }
            }
        }
        if params.with_hands {
            let fh = params.hand_force_max_n;
            for h in 0..2 {
                if hand_on[h] {
                    let o = 12 + 3 * h;
                    let lim = [
                        (0.0, fh),
                        (-params.mu_hand * fh, params.mu_hand * fh),
                        (-params.mu_hand * fh, params.mu_hand * fh),
                    ];
                    for (j, (l, hv)) in lim.iter().enumerate() {
                        lo[o + j] = *l;
                        hi[o + j] = *hv;
                    }
                }
            }
        }
        u_min.push(lo);
        u_max.push(hi);
    }
    let w = &params.weights;
    let q_diag: Vec<f64> = w
        .q_com
        .iter()
        .chain(&w.q_lin_mom)
        .chain(&w.q_ang_mom)
        .copied()
        .collect();
    let qf_diag = q_diag.iter().map(|q| q * w.terminal_scale).collect();
    let mut r_diag = Vec::with_capacity(nu);
    for _ in 0..2 {
        r_diag.extend([w.r_force; 3]);
        r_diag.extend([w.r_moment; 3]);
    }
    if params.with_hands {
        r_diag.extend([w.r_hand_force; 6]);
    }
    let cones = match params.friction_cone {
        FrictionConeMode::Box => None,
        mode => Some(FrictionCones {
            kind: if mode == FrictionConeMode::Pyramid {
                ConeKind::Pyramid
            } else {
                ConeKind::SecondOrder
            },
            groups: vec![
                ConeGroup {
                    first_input: 0,
                    mu: params.mu,
                },
                ConeGroup {
                    first_input: 6,
                    mu: params.mu,
                },
            ],
        }),
    };
    let mut up = u_prev.to_vec();
    up.resize(nu, 0.0);
    let k0 = f64x3(input.ang_mom_world_kgm2ps);
    let l0 = f64x3(input.lin_mom_world_kgmps);
    let problem = MpcProblem {
        nx: NX,
        nu,
        horizon_steps: n,
        a: vec![a],
        b,
        e: vec![e],
        x0: vec![
            c0[0], c0[1], c0[2], l0[0], l0[1], l0[2], k0[0], k0[1], k0[2],
        ],
        u_prev: up,
        x_ref,
        u_ref: vec![vec![0.0; nu]; n],
        weights: Weights {
            q_diag,
            qf_diag,
            r_diag: r_diag.clone(),
            r_rate_diag: vec![w.r_rate; nu],
        },
        x_min: Vec::new(),
        x_max: Vec::new(),
        u_min,
        u_max,
        cones,
    };
    (
        problem,
        ContactPlan {
            stance,
            footholds_world_m: footholds,
            landing_targets: landing,
            state_refs,
        },
    )
}

/// The batched centroidal planner: builds every env's problem and solves the batch with
/// π^n MPC (f32), warm-started from each env's shifted previous solution, keeping u_prev.
#[derive(Debug)]
pub struct CentroidalPlanner {
    params: CentroidalParams,
    num_envs: usize,
    solver: PiMpcSolver<f32>,
    problems: Vec<MpcProblem>,
    u_prev: Vec<Vec<f64>>,
    plans: Vec<CentroidalPlan>,
}

impl CentroidalPlanner {
    /// Creates a planner for `num_envs` envs.
    pub fn new(params: CentroidalParams, num_envs: usize) -> Result<Self, MpcError> {
        params.validate()?;
        let solver = PiMpcSolver::new(
            params.solver,
            num_envs,
            NX,
            params.nu(),
            params.horizon_steps,
        )?;
        Ok(Self {
            u_prev: vec![vec![0.0; params.nu()]; num_envs],
            plans: vec![CentroidalPlan::default(); num_envs],
            problems: Vec::new(),
            params,
            num_envs,
            solver,
        })
    }

    /// Current parameters.
    pub fn params(&self) -> &CentroidalParams {
        &self.params
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Live parameter edit. Keeps warm starts and u_prev unless the horizon or the input count
    /// changes (then the solver is re-allocated and every env starts cold with u_prev = 0).
    pub fn set_params(&mut self, params: CentroidalParams) -> Result<(), MpcError> {
        params.validate()?;
        if params.horizon_steps != self.params.horizon_steps || params.nu() != self.params.nu() {
            self.solver = PiMpcSolver::new(
                params.solver,
                self.num_envs,
                NX,
                params.nu(),
                params.horizon_steps,
            )?;
            self.u_prev = vec![vec![0.0; params.nu()]; self.num_envs];
        } else {
            self.solver.set_settings(params.solver)?;
        }
        self.params = params;
        Ok(())
    }

    /// Zeroes u_prev, the stored plan and the warm start of env `env` (call on env reset).
    pub fn reset_env(&mut self, env: usize) -> Result<(), MpcError> {
        self.solver.reset_env(env)?;
        if let Some(u) = self.u_prev.get_mut(env) {
            u.iter_mut().for_each(|v| *v = 0.0);
        }
        if let Some(p) = self.plans.get_mut(env) {
            *p = CentroidalPlan::default();
        }
        Ok(())
    }

    /// Plans of the last call.
    pub fn plans(&self) -> &[CentroidalPlan] {
        &self.plans
    }

    /// The problems built by the last call (for "check against reference").
    pub fn last_problems(&self) -> &[MpcProblem] {
        &self.problems
    }

    /// Builds and solves all envs. Errors only on a wrong input count; NaN inputs give a
    /// `NumericalError` plan for that env (its u_prev is kept).
    pub fn plan(&mut self, inputs: &[CentroidalInput]) -> Result<&[CentroidalPlan], MpcError> {
        if inputs.len() != self.num_envs {
            return Err(MpcError::EnvCount {
                what: "CentroidalPlanner::plan",
                expected: self.num_envs,
                got: inputs.len(),
            });
        }
        let params = &self.params;
        let built: Vec<(MpcProblem, ContactPlan)> = inputs
            .par_iter()
            .zip(self.u_prev.par_iter())
            .map(|(inp, up)| build_centroidal_problem(params, inp, up))
            .collect();
        let mut contacts = Vec::with_capacity(built.len());
        self.problems.clear();
        for (p, c) in built {
            self.problems.push(p);
            contacts.push(c);
        }
        let mode = if params.warm_start {
            WarmStart::Shifted
        } else {
            WarmStart::Cold
        };
        let sols = self.solver.solve(&self.problems, mode)?;
        let dt = params.dt_secs as f32;
        let hands = params.with_hands;
        for (((plan, sol), contact), up) in self
            .plans
            .iter_mut()
            .zip(sols)
            .zip(contacts)
            .zip(self.u_prev.iter_mut())
        {
            plan.dt_secs = dt;
            plan.status = sol.status;
            plan.iterations = sol.iterations;
            plan.residual = sol.residual as f32;
            plan.states = sol
                .x
                .iter()
                .map(|x| {
                    let mut s = [0.0f32; NX];
                    for (d, v) in s.iter_mut().zip(x) {
                        *d = *v as f32;
                    }
                    s
                })
                .collect();
            let g = |u: &[f64], i: usize| u.get(i).copied().unwrap_or(0.0) as f32;
            plan.foot_wrenches = sol
                .u
                .iter()
                .map(|u| {
                    let mut w = [[0.0f32; 6]; 2];
                    for f in 0..2 {
                        for j in 0..6 {
                            w[f][j] = g(u, 6 * f + j);
                        }
                    }
                    w
                })
                .collect();
            plan.hand_forces = sol
                .u
                .iter()
                .map(|u| {
                    let mut w = [[0.0f32; 3]; 2];
                    if hands {
                        for h in 0..2 {
                            for j in 0..3 {
                                w[h][j] = g(u, 12 + 3 * h + j);
                            }
                        }
                    }
                    w
                })
                .collect();
            plan.contact = contact;
            if sol.status != SolveStatus::NumericalError
                && let Some(u0) = sol.u.first()
            {
                up.clone_from(u0);
            }
        }
        Ok(&self.plans)
    }
}
