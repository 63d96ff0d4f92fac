//! The observation manager: named groups (`actor` deployable with uniform noise, `critic`
//! privileged without), each the concatenation of its terms in config order.
use super::config::{ObsEntry, ObsGroupConfig, ObsKind};
use super::math::sub;
use super::rng::EnvRng;
use super::state::{FootHistory, JointInfo, RobotFrame};
use super::term_map::TermMap;
use crate::rl::vec_env::ObsGroupSpec;

/// Everything an observation term reads for one env.
#[derive(Debug, Clone, Copy)]
pub struct ObsInputs<'a> {
    /// The robot now.
    pub frame: &'a RobotFrame,
    /// Foot histories (left, right).
    pub feet: &'a [FootHistory; 2],
    /// Joint defaults.
    pub joints: &'a JointInfo,
    /// The last raw action.
    pub last_action: &'a [f32],
    /// Body-frame command.
    pub command: [f32; 3],
    /// Gait phase.
    pub phase_rad: f32,
    /// ĉ(τ) of the sliding MPC target (world), if a plan exists.
    pub mpc_com_ref: Option<[f32; 3]>,
    /// k̂(τ) of the sliding MPC target, if a plan exists.
    pub mpc_k_ref: Option<[f32; 3]>,
    /// Ground height [m].
    pub ground_z_m: f32,
}

/// Dimension of one term for a robot with `num_joints` joints.
pub fn term_dim(kind: ObsKind, num_joints: usize) -> usize {
    match kind {
        ObsKind::BaseAngVel
        | ObsKind::BaseLinVel
        | ObsKind::ProjectedGravity
        | ObsKind::VelocityCommand
        | ObsKind::MpcComRef
        | ObsKind::MpcKRef => 3,
        ObsKind::JointPosRel | ObsKind::JointVel | ObsKind::LastAction => num_joints,
        ObsKind::GaitClock | ObsKind::FootHeight | ObsKind::FootAirTime | ObsKind::FootContact => 2,
        ObsKind::FootContactForce => 6,
    }
}

fn slog(x: f32) -> f32 {
    x.signum() * x.abs().ln_1p()
}

/// Appends one term's values to `out`.
pub fn write_term(kind: ObsKind, x: &ObsInputs<'_>, out: &mut Vec<f32>) {
    let f = x.frame;
    match kind {
        ObsKind::BaseAngVel => out.extend_from_slice(&f.base_ang_vel_base()),
        ObsKind::BaseLinVel => out.extend_from_slice(&f.base_lin_vel_base()),
        ObsKind::ProjectedGravity => out.extend_from_slice(&f.projected_gravity()),
        ObsKind::JointPosRel => {
            for (j, q) in f.joint_pos_rad.iter().enumerate() {
                out.push(q - x.joints.default_pos_rad.get(j).copied().unwrap_or(0.0));
            }
        }
        ObsKind::JointVel => out.extend_from_slice(&f.joint_vel_rad_s),
        ObsKind::LastAction => out.extend_from_slice(x.last_action),
        ObsKind::VelocityCommand => out.extend_from_slice(&x.command),
        ObsKind::GaitClock => out.extend_from_slice(&[x.phase_rad.sin(), x.phase_rad.cos()]),
        ObsKind::FootHeight => out.extend(f.feet.iter().map(|ft| ft.pos_m[2] - x.ground_z_m)),
        ObsKind::FootAirTime => out.extend(x.feet.iter().map(|h| h.air_time_secs)),
        ObsKind::FootContact => out.extend(
            f.feet
                .iter()
                .map(|ft| if ft.in_contact { 1.0 } else { 0.0 }),
        ),
        ObsKind::FootContactForce => {
            for ft in &f.feet {
                out.extend(ft.force_n.iter().map(|v| slog(*v)));
            }
        }
        ObsKind::MpcComRef => match x.mpc_com_ref {
            Some(c) => out.extend_from_slice(&sub(c, f.com_m)),
            None => out.extend_from_slice(&[0.0; 3]),
        },
        ObsKind::MpcKRef => out.extend_from_slice(&x.mpc_k_ref.unwrap_or([0.0; 3])),
    }
}

/// One group's layout and buffer.
#[derive(Debug, Clone)]
pub struct ObsGroup {
    /// Layout (name, dim, term dims) as the learner sees it.
    pub spec: ObsGroupSpec,
    terms: Vec<(ObsKind, f32)>,
    noise: bool,
    /// `[num_envs × dim]`.
    pub buffer: Vec<f32>,
    scratch: Vec<f32>,
}

impl ObsGroup {
    /// A group named `name` from its config.
    pub fn new(name: &str, cfg: &ObsGroupConfig, num_joints: usize, num_envs: usize) -> Self {
        let terms_cfg: &TermMap<ObsEntry> = &cfg.terms;
        let spec_terms: Vec<(String, usize)> = terms_cfg
            .iter()
            .map(|(n, e)| (n.to_string(), term_dim(e.kind, num_joints)))
            .collect();
        let dim = spec_terms.iter().map(|(_, d)| d).sum();
        Self {
            spec: ObsGroupSpec {
                name: name.to_string(),
                dim,
                terms: spec_terms,
            },
            terms: terms_cfg.iter().map(|(_, e)| (e.kind, e.noise)).collect(),
            noise: cfg.enable_noise,
            buffer: vec![0.0; num_envs * dim],
            scratch: Vec::with_capacity(dim),
        }
    }

    /// Whether noise is added.
    pub fn noise_enabled(&self) -> bool {
        self.noise
    }

    /// Switches noise on or off (play/eval switch it off).
    pub fn set_noise(&mut self, on: bool) {
        self.noise = on;
    }

    /// Writes env `env`'s observation (with noise from `rng` when enabled).
    pub fn compute_env(&mut self, env: usize, x: &ObsInputs<'_>, rng: &mut EnvRng) {
        let dim = self.spec.dim;
        self.scratch.clear();
        for &(kind, noise) in &self.terms {
            let start = self.scratch.len();
            write_term(kind, x, &mut self.scratch);
            // A short term (e.g. fewer joints reported) is padded so the layout never shifts.
            let want = start + term_dim(kind, x.joints.default_pos_rad.len());
            self.scratch.resize(want, 0.0);
            if self.noise && noise > 0.0 {
                for v in self.scratch.get_mut(start..).unwrap_or(&mut []) {
                    *v += rng.symmetric(noise);
                }
            }
        }
        self.scratch.resize(dim, 0.0);
        if let Some(dst) = self.buffer.get_mut(env * dim..(env + 1) * dim) {
            for (d, s) in dst.iter_mut().zip(&self.scratch) {
                *d = if s.is_finite() { *s } else { 0.0 };
            }
        }
    }
}
