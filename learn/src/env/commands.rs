//! The body-frame velocity command term (mjlab `UniformVelocityCommand`, spec §3.4):
//! resampled every U(3, 8) s per env, a fraction standing (all zero), a fraction
//! heading-controlled (ω_z = clip(k · wrap(heading_target − heading), ω range)).
use super::config::{VelocityCommandConfig, VelocityRanges};
use super::math::wrap_angle;
use super::rng::EnvRng;

/// Per-env command state.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityCommandTerm {
    cfg: VelocityCommandConfig,
    ranges: VelocityRanges,
    /// `[num_envs]` (v_x, v_y, ω_z), body frame.
    command: Vec<[f32; 3]>,
    time_left_secs: Vec<f32>,
    heading_target_rad: Vec<f32>,
    heading_env: Vec<bool>,
    standing_env: Vec<bool>,
    rngs: Vec<EnvRng>,
    /// Fixed commands (play/eval protocols) override sampling when set.
    fixed: Vec<Option<[f32; 3]>>,
}

impl VelocityCommandTerm {
    /// A term for `num_envs` envs; env `i` draws from stream (seed, i).
    pub fn new(cfg: &VelocityCommandConfig, num_envs: usize, seed: u64) -> Self {
        Self {
            cfg: cfg.clone(),
            ranges: cfg.ranges.clone(),
            command: vec![[0.0; 3]; num_envs],
            time_left_secs: vec![0.0; num_envs],
            heading_target_rad: vec![0.0; num_envs],
            heading_env: vec![false; num_envs],
            standing_env: vec![false; num_envs],
            rngs: (0..num_envs)
                .map(|i| EnvRng::new(seed, i as u64, 0xC0_44A4D))
                .collect(),
            fixed: vec![None; num_envs],
        }
    }

    /// The commands, `[num_envs]` (v_x, v_y, ω_z).
    pub fn commands(&self) -> &[[f32; 3]] {
        &self.command
    }

    /// Env `env`'s command (zero for an unknown env).
    pub fn command(&self, env: usize) -> [f32; 3] {
        self.command.get(env).copied().unwrap_or([0.0; 3])
    }

    /// True when env `env`'s current command is a standing one.
    pub fn is_standing(&self, env: usize) -> bool {
        self.standing_env.get(env).copied().unwrap_or(false)
    }

    /// The current sampling ranges.
    pub fn ranges(&self) -> &VelocityRanges {
        &self.ranges
    }

    /// Replaces the sampling ranges (curriculum hook); takes effect at the next resample.
    pub fn set_ranges(&mut self, ranges: VelocityRanges) {
        self.ranges = ranges;
    }

    /// The share of standing envs at each resample.
    pub fn rel_standing_envs(&self) -> f32 {
        self.cfg.rel_standing_envs
    }

    /// Replaces the share of standing envs (curriculum hook); takes effect at the next
    /// resample. The draws per resample are the same at every share.
    pub fn set_rel_standing_envs(&mut self, share: f32) {
        self.cfg.rel_standing_envs = share;
    }

    /// Pins env `env` to a fixed command (`None` returns it to sampling).
    pub fn set_fixed(&mut self, env: usize, command: Option<[f32; 3]>) {
        if let Some(f) = self.fixed.get_mut(env) {
            *f = command;
        }
        if let (Some(c), Some(cmd)) = (self.command.get_mut(env), command) {
            *c = cmd;
        }
    }

    /// Draws a new command for env `env` and its next resampling time.
    pub fn resample(&mut self, env: usize) {
        let (Some(rng), Some(cmd)) = (self.rngs.get_mut(env), self.command.get_mut(env)) else {
            return;
        };
        let r = &self.ranges;
        let t = self.cfg.resampling_time_range_secs;
        if let Some(left) = self.time_left_secs.get_mut(env) {
            *left = rng.uniform(t[0], t[1]);
        }
        let vx = rng.uniform(r.lin_vel_x_m_s[0], r.lin_vel_x_m_s[1]);
        let vy = rng.uniform(r.lin_vel_y_m_s[0], r.lin_vel_y_m_s[1]);
        let wz = rng.uniform(r.ang_vel_z_rad_s[0], r.ang_vel_z_rad_s[1]);
        let heading = rng.uniform(r.heading_rad[0], r.heading_rad[1]);
        let is_heading = rng.unit() < self.cfg.rel_heading_envs;
        let is_standing = rng.unit() < self.cfg.rel_standing_envs;
        *cmd = if is_standing { [0.0; 3] } else { [vx, vy, wz] };
        if let Some(h) = self.heading_target_rad.get_mut(env) {
            *h = heading;
        }
        if let Some(h) = self.heading_env.get_mut(env) {
            *h = is_heading && !is_standing;
        }
        if let Some(s) = self.standing_env.get_mut(env) {
            *s = is_standing;
        }
        if let Some(Some(f)) = self.fixed.get(env) {
            *cmd = *f;
        }
    }

    /// One policy step: count down, resample envs whose time is up, and apply heading control
    /// with the env's current yaw (`yaw_rad[env]`).
    pub fn step(&mut self, step_dt_secs: f32, yaw_rad: &[f32]) {
        for env in 0..self.command.len() {
            let due = match self.time_left_secs.get_mut(env) {
                Some(t) => {
                    *t -= step_dt_secs;
                    *t <= 0.0
                }
                None => false,
            };
            if due {
                self.resample(env);
            }
            if self.fixed.get(env).copied().flatten().is_some() {
                continue;
            }
            let heading = self.heading_env.get(env).copied().unwrap_or(false);
            if heading {
                let target = self.heading_target_rad.get(env).copied().unwrap_or(0.0);
                let yaw = yaw_rad.get(env).copied().unwrap_or(0.0);
                let r = self.ranges.ang_vel_z_rad_s;
                let w = (self.cfg.heading_control_stiffness * wrap_angle(target - yaw))
                    .clamp(r[0], r[1]);
                if let Some(c) = self.command.get_mut(env) {
                    c[2] = w;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampling_respects_ranges_and_fractions() {
        let cfg = VelocityCommandConfig::default();
        let n = 4000;
        let mut t = VelocityCommandTerm::new(&cfg, n, 5);
        for e in 0..n {
            t.resample(e);
        }
        let standing = (0..n).filter(|&e| t.is_standing(e)).count() as f32 / n as f32;
        // 10 % standing; binomial standard error sqrt(0.09/4000) = 0.0047.
        assert!((standing - 0.1).abs() < 0.02, "{standing}");
        for c in t.commands() {
            assert!((-0.5..=1.0).contains(&c[0]) && (-0.75..=0.75).contains(&c[1]));
        }
        let heading = (0..n).filter(|&e| t.heading_env[e]).count() as f32 / n as f32;
        // 30 % of the 90 % moving resamples.
        assert!((heading - 0.27).abs() < 0.03, "{heading}");
        for &s in &t.time_left_secs {
            assert!((3.0..=8.0).contains(&s));
        }
    }

    #[test]
    fn heading_control_is_clipped_proportional() {
        let cfg = VelocityCommandConfig::default();
        let mut t = VelocityCommandTerm::new(&cfg, 1, 1);
        t.heading_env[0] = true;
        t.heading_target_rad[0] = 1.0;
        t.time_left_secs[0] = 10.0;
        t.step(0.02, &[0.6]);
        assert!((t.command(0)[2] - 0.5 * 0.4).abs() < 1e-6);
        t.heading_target_rad[0] = 3.0;
        t.step(0.02, &[0.0]);
        assert_eq!(t.command(0)[2], 1.0);
    }
}
