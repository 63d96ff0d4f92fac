//! The gait phase clock (spec §1.7) and the stance/swing rules of the reward terms. The MPC
//! contact schedule and footholds are built by `mpcrl-mpc` from the same phase.
use super::config::GaitConfig;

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
        Self {
            phase_rad: vec![0.0; num_envs],
            moving: vec![false; num_envs],
        }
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
                *p = if cmd[1] < 0.0 {
                    std::f32::consts::PI
                } else {
                    0.0
                };
                *m = true;
            }
            *p = (*p + two_pi * step_dt_secs / cfg.period_secs).rem_euclid(two_pi);
        } else {
            *m = false;
            *p *= cfg.standing_decay;
        }
    }
}

/// Stance flags (left, right) of the *reward* clock at phase φ (spec §4.2 `foot_gait`):
/// stance iff sin(φ + 2π·offset) < threshold.
pub fn desired_stance(phase_rad: f32, offsets: [f32; 2], threshold: f32) -> [bool; 2] {
    let two_pi = 2.0 * std::f32::consts::PI;
    [
        (phase_rad + two_pi * offsets[0]).sin() < threshold,
        (phase_rad + two_pi * offsets[1]).sin() < threshold,
    ]
}

/// Swing flags of the MPC clock at φ (spec §4.1 `mpc_foot`): left swings iff sin(φ+π) ≥ 0,
/// right iff sin φ ≥ 0.
pub fn mpc_swing(phase_rad: f32) -> [bool; 2] {
    [
        (phase_rad + std::f32::consts::PI).sin() >= 0.0,
        phase_rad.sin() >= 0.0,
    ]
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
    fn reward_and_mpc_clocks() {
        // φ = 0.3: sin φ > 0 → right swings in the MPC clock, left is in stance.
        assert_eq!(mpc_swing(0.3), [false, true]);
        // Reward clock, offsets (left 0.5, right 0): right stance iff sin φ < 0.5.
        assert_eq!(desired_stance(0.3, [0.5, 0.0], 0.5), [true, true]);
        assert_eq!(desired_stance(1.2, [0.5, 0.0], 0.5), [true, false]);
    }
}
