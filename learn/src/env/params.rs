//! How each config parameter may change while an env runs (design guide: `ParamSpec`
//! Live / Rebuild / Restart). Edits go through [`ManagerEnv::apply_edit`] at a step boundary.
//!
//! - **Live**: applies from the next step — reward weights, command ranges, landmark mode.
//! - **Rebuild**: rebuilds one component in place, keeping env state — `env.mpc.params.*`
//!   (the planner keeps warm starts unless the horizon changes).
//! - **Restart**: everything else (robot, env count, observation layout, …) needs a new env.
use super::config::{LandmarkMode, TaskConfig};
use super::error::{ConfigError, EnvError};
use super::manager_env::ManagerEnv;
use super::overrides::{Override, apply_overrides};

/// How a parameter may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamClass {
    /// Next step.
    Live,
    /// Rebuild one component in place.
    Rebuild,
    /// Restart the session.
    Restart,
}

/// One tunable parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpec {
    /// Dotted path (`env.rewards.mpc_com.weight`).
    pub path: String,
    /// How it may change.
    pub class: ParamClass,
    /// Unit, "" when none.
    pub unit: &'static str,
}

/// The class of a dotted path (snake_case).
pub fn param_class(path: &str) -> ParamClass {
    let p: Vec<&str> = path.split('.').collect();
    match p.as_slice() {
        ["env", "rewards", _, "weight"] => ParamClass::Live,
        ["env", "commands", "twist", "ranges", _] => ParamClass::Live,
        ["env", "mpc", "landmark_mode"] => ParamClass::Live,
        ["env", "mpc", "params", ..] => ParamClass::Rebuild,
        _ => ParamClass::Restart,
    }
}

/// The Live and Rebuild parameters of a config (everything else is Restart).
pub fn param_specs(cfg: &TaskConfig) -> Vec<ParamSpec> {
    let mut out: Vec<ParamSpec> = cfg
        .env
        .rewards
        .names()
        .map(|n| ParamSpec {
            path: format!("env.rewards.{n}.weight"),
            class: ParamClass::Live,
            unit: "",
        })
        .collect();
    for (f, unit) in [
        ("lin_vel_x_m_s", "m/s"),
        ("lin_vel_y_m_s", "m/s"),
        ("ang_vel_z_rad_s", "rad/s"),
        ("heading_rad", "rad"),
    ] {
        out.push(ParamSpec {
            path: format!("env.commands.twist.ranges.{f}"),
            class: ParamClass::Live,
            unit,
        });
    }
    if cfg.env.mpc.enabled {
        out.push(ParamSpec {
            path: "env.mpc.landmark_mode".into(),
            class: ParamClass::Live,
            unit: "",
        });
        if let Ok(toml::Value::Table(t)) = toml::Value::try_from(&cfg.env.mpc.params) {
            for (k, v) in t.iter() {
                if !v.is_table() {
                    out.push(ParamSpec {
                        path: format!("env.mpc.params.{k}"),
                        class: ParamClass::Rebuild,
                        unit: "",
                    });
                }
            }
        }
    }
    out
}

fn bad(path: &str, got: &str, expected: &str) -> EnvError {
    EnvError::Config(ConfigError::Invalid {
        path: path.into(),
        got: got.into(),
        expected: expected.into(),
    })
}

impl ManagerEnv {
    /// Applies one edit `path = value` (dotted, kebab or snake case) if its class allows it
    /// while running; returns the class. Restart parameters are refused with an error.
    pub fn apply_edit(&mut self, path: &str, value: &str) -> Result<ParamClass, EnvError> {
        let path = path.trim_start_matches("--").replace('-', "_");
        let class = param_class(&path);
        let parts: Vec<&str> = path.split('.').collect();
        match (class, parts.as_slice()) {
            (ParamClass::Live, ["env", "rewards", name, "weight"]) => {
                let w: f32 = value
                    .trim()
                    .parse()
                    .map_err(|_| bad(&path, value, "a number"))?;
                if !self.set_reward_weight(name, w) {
                    return Err(bad(
                        &path,
                        value,
                        "an existing reward term and a finite weight",
                    ));
                }
            }
            (ParamClass::Live, ["env", "commands", "twist", "ranges", _]) => {
                let mut cfg = self.config().clone();
                let ranges =
                    edit_config(&mut cfg, &path, value).map(|c| c.env.commands.twist.ranges)?;
                self.set_command_ranges(ranges);
            }
            (ParamClass::Live, ["env", "mpc", "landmark_mode"]) => {
                let mode = match value.trim() {
                    "plan" => LandmarkMode::Plan,
                    "time_aligned" | "time-aligned" => LandmarkMode::TimeAligned,
                    _ => return Err(bad(&path, value, "plan or time_aligned")),
                };
                self.set_landmark_mode(mode);
            }
            (ParamClass::Rebuild, _) => {
                let mut cfg = self.config().clone();
                let params = edit_config(&mut cfg, &path, value)?.env.mpc.params;
                self.set_mpc_params(params)?;
            }
            _ => {
                return Err(bad(
                    &path,
                    value,
                    "a Live or Rebuild parameter (this one needs a restart)",
                ));
            }
        }
        Ok(class)
    }
}

fn edit_config(cfg: &mut TaskConfig, path: &str, value: &str) -> Result<TaskConfig, EnvError> {
    let mut table = toml::Table::try_from(&*cfg).map_err(|e| bad(path, value, &e.to_string()))?;
    let o = Override {
        flag: path.to_string(),
        path: path.split('.').map(str::to_string).collect(),
        value: value.to_string(),
    };
    apply_overrides(&mut table, &[o])?;
    let new: TaskConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| bad(path, value, &e.to_string()))?;
    new.validate()?;
    Ok(new)
}
