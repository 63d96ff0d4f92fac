//! The gait phase clock and the MPC contact schedule with Raibert-style footholds (spec §1.7).
use super::config::GaitConfig;
use super::math::rotate_z;

/// Feet are indexed `LEFT = 0`, `RIGHT = 1` everywhere in this module tree.
pub const LEFT: usize = 0;
/// See [`LEFT`].
pub const RIGHT: usize = 1;

/// s_cmd = ‖v_cmd,xy‖ + |ω_cmd|: the speed measure that gates the clock and many rewards.
pub fn command_speed(cmd: [f32; 3]) -> f32 {
    (cmd[0] * cmd[0] + cmd[1] * cmd[1]).sqrt() + cmd[2].abs()
}

/// Per-env gait phase φ.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitClock {
    phase_rad: Vec<f32>,
    moving: Vec<bool>,
}

impl GaitClock {
    /// All phases 0, all standing.
    pub fn new(num_envs: usize) -> Self {
        Self { phase_rad: vec![0.0; num_envs], moving: vec![false; num_envs] }
    }
    /// φ of env `env` (0 for an unknown env).
    pub fn phase_rad(&self, env: usize) -> f32 {
        self.phase_rad.get(env).copied().unwrap_or(0.0)
    }
    /// All phases.
    pub fn phases(&self) -> &[f32] {
        &self.phase_rad
    }
    /// Episode reset: φ := 0.
    pub fn reset(&mut self, env: usize) {
        if let Some(p) = self.phase_rad.get_mut(env) {
            *p = 0.0;
        }
        if let Some(m) = self.moving.get_mut(env) {
            *m = false;
        }
    }
    /// One policy step: advance by 2π·dt/T while s_cmd > threshold, else decay toward 0.
    /// On the switch from standing to moving, φ := π when v_y,cmd < 0, else 0.
    pub fn step(&mut self, env: usize, cmd: [f32; 3], cfg: &GaitConfig, step_dt_secs: f32) {
        let (Some(p), Some(m)) = (self.phase_rad.get_mut(env), self.moving.get_mut(env)) else {
            return;
        };
        let two_pi = 2.0 * std::f32::consts::PI;
        if command_speed(cmd) > cfg.moving_threshold {
            if !*m {
                *p = if cmd[1] < 0.0 { std::f32::consts::PI } else { 0.0 };
                *m = true;
            }
            *p = (*p + two_pi * step_dt_secs / cfg.period_secs).rem_euclid(two_pi);
        } else {
            *m = false;
            *p *= cfg.standing_decay;
        }
    }
}

/// Stance flags (left, right) over the horizon k = 0…N−1: φ_k = φ + 2π·dt·k/T;
/// right in stance iff sin φ_k < cos(π·duty), left iff sin(φ_k + π) < cos(π·duty).
pub fn stance_schedule(phase_rad: f32, cfg: &GaitConfig, mpc_dt_secs: f32, n: usize) -> Vec<[bool; 2]> {
    let theta = (std::f32::consts::PI * cfg.duty_factor).cos();
    (0..n)
        .map(|k| {
            let phi = phase_rad + 2.0 * std::f32::consts::PI * mpc_dt_secs * k as f32 / cfg.period_secs;
            let right = phi.sin() < theta;
            let left = (phi + std::f32::consts::PI).sin() < theta;
            [left, right]
        })
        .collect()
}

/// Stance flags (left, right) of the *reward* clock at phase φ (spec §4.2 `foot_gait`):
/// stance iff sin(φ + 2π·offset) < threshold.
pub fn desired_stance(phase_rad: f32, offsets: [f32; 2], threshold: f32) -> [bool; 2] {
    let two_pi = 2.0 * std::f32::consts::PI;
    [(phase_rad + two_pi * offsets[0]).sin() < threshold, (phase_rad + two_pi * offsets[1]).sin() < threshold]
}

/// Swing flags of the MPC clock at φ (spec §4.1 `mpc_foot`): left swings iff sin(φ+π) ≥ 0,
/// right iff sin φ ≥ 0.
pub fn mpc_swing(phase_rad: f32) -> [bool; 2] {
    [(phase_rad + std::f32::consts::PI).sin() >= 0.0, phase_rad.sin() >= 0.0]
}

/// Foot positions per stage and the first touchdown of each foot.
#[derive(Debug, Clone, PartialEq)]
pub struct Footholds {
    /// `[N][foot]` planned contact position (world) per stage.
    pub positions_m: Vec<[[f32; 3]; 2]>,
    /// Per foot: the position at its first touchdown stage, if the horizon has one.
    pub landing_targets_m: [Option<[f32; 3]>; 2],
}

/// Raibert footholds (spec §1.7): at a touchdown stage k ≥ 1 the foot moves to
/// a_k + v_k·T/4 + s·h·(−sin ψ_k, cos ψ_k), s = +1 left, −1 right; z = max(z_now, 0).
#[allow(clippy::too_many_arguments)]
pub fn footholds(
    schedule: &[[bool; 2]],
    com_xy_m: [f32; 2],
    yaw_rad: f32,
    cmd_body: [f32; 3],
    feet_now_m: [[f32; 3]; 2],
    period_secs: f32,
    hip_offset_m: f32,
    mpc_dt_secs: f32,
) -> Footholds {
    let mut current = feet_now_m;
    let mut positions = Vec::with_capacity(schedule.len());
    let mut landing: [Option<[f32; 3]>; 2] = [None, None];
    let mut arc = com_xy_m;
    let mut prev: Option<[bool; 2]> = None;
    for (k, stance) in schedule.iter().enumerate() {
        let yaw_k = yaw_rad + cmd_body[2] * k as f32 * mpc_dt_secs;
        let v_k = rotate_z(yaw_k, [cmd_body[0], cmd_body[1]]);
        arc = [arc[0] + v_k[0] * mpc_dt_secs, arc[1] + v_k[1] * mpc_dt_secs];
        if let Some(prev) = prev {
            for foot in [LEFT, RIGHT] {
                let (Some(&st), Some(&was)) = (stance.get(foot), prev.get(foot)) else { continue };
                if st && !was {
                    let side = if foot == LEFT { 1.0 } else { -1.0 };
                    let (s, c) = yaw_k.sin_cos();
                    let lead = 0.5 * period_secs * 0.5;
                    let z = feet_now_m[foot][2].max(0.0);
                    let p = [
                        arc[0] + v_k[0] * lead - side * hip_offset_m * s,
                        arc[1] + v_k[1] * lead + side * hip_offset_m * c,
                        z,
                    ];
                    current[foot] = p;
                    if landing[foot].is_none() {
                        landing[foot] = Some(p);
                    }
                }
            }
        }
        positions.push(current);
        prev = Some(*stance);
    }
    Footholds { positions_m: positions, landing_targets_m: landing }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_advances_decays_and_restarts_by_lateral_sign() {
        let cfg = GaitConfig::default();
        let mut c = GaitClock::new(1);
        c.step(0, [0.5, 0.0, 0.0], &cfg, 0.02);
        let d = 2.0 * std::f32::consts::PI * 0.02 / 0.9;
        assert!((c.phase_rad(0) - d).abs() < 1e-6);
        c.step(0, [0.0, 0.0, 0.0], &cfg, 0.02);
        assert!((c.phase_rad(0) - 0.95 * d).abs() < 1e-6);
        c.step(0, [0.0, -0.5, 0.0], &cfg, 0.02);
        assert!((c.phase_rad(0) - (std::f32::consts::PI + d)).abs() < 1e-5);
    }

    #[test]
    fn duty_half_schedule_alternates_single_support() {
        let cfg = GaitConfig::default();
        // φ = 0.1: sin > 0 → right swing, left stance.
        let s = stance_schedule(0.1, &cfg, 0.07, 10);
        assert_eq!(s[0], [true, false]);
        for st in &s {
            assert!(st[0] != st[1], "duty 0.5 has no double support: {st:?}");
        }
        // After half a period (0.45 s ≈ stage 6.4) the feet swap.
        assert_eq!(s[7], [false, true]);
    }

    #[test]
    fn touchdown_footholds_follow_raibert_rule() {
        // Standing still at yaw 0, zero command: right foot touches down at the first stage
        // where it is in stance after swing; the target is the CoM arc ± hip offset.
        let sched = vec![[true, false], [true, false], [false, true], [false, true]];
        let feet = [[0.0, 0.1, 0.02], [0.0, -0.1, 0.03]];
        let f = footholds(&sched, [1.0, 2.0], 0.0, [0.0, 0.0, 0.0], feet, 0.9, 0.1, 0.07);
        assert_eq!(f.landing_targets_m[LEFT], None);
        let r = f.landing_targets_m[RIGHT].unwrap();
        assert!((r[0] - 1.0).abs() < 1e-6 && (r[1] - 1.9).abs() < 1e-6 && (r[2] - 0.03).abs() < 1e-6);
        assert_eq!(f.positions_m[1][RIGHT], feet[RIGHT]);
        assert_eq!(f.positions_m[2][RIGHT], r);
        // Walking forward at 1 m/s: touchdown at stage 2 → arc = 3 dt, lead T/4.
        let f = footholds(&sched, [0.0, 0.0], 0.0, [1.0, 0.0, 0.0], feet, 0.9, 0.1, 0.07);
        let r = f.landing_targets_m[RIGHT].unwrap();
        assert!((r[0] - (3.0 * 0.07 + 0.225)).abs() < 1e-6, "{r:?}");
    }
}
