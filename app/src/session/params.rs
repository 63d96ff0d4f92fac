//! Live parameters: every tunable declares how it may change (Live / Rebuild / Restart).

use serde::{Deserialize, Serialize};

/// How a parameter may change while a session runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamClass {
    /// Applies at the next control step (reward weights, gains, command, push).
    Live,
    /// Re-allocates a component in place at the next step boundary (MPC horizon, rate, solver
    /// settings) and keeps the env state.
    Rebuild,
    /// Rebuilds the env (env count, robot); the env state is reset.
    Restart,
}

impl ParamClass {
    /// Short badge text shown next to the parameter in the editor.
    pub fn badge(self) -> &'static str {
        match self {
            Self::Live => "LIVE",
            Self::Rebuild => "REBUILD",
            Self::Restart => "RESTART",
        }
    }

    /// What the badge means, for tooltips.
    pub fn explanation(self) -> &'static str {
        match self {
            Self::Live => "applies at the next control step",
            Self::Rebuild => {
                "re-allocates the component at the next step boundary; env state is kept"
            }
            Self::Restart => "rebuilds the env at the next step boundary; env state is reset",
        }
    }
}

/// One tunable parameter: its dotted path, class, range, unit and current value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamSpec {
    /// Dotted path, e.g. `rewards.upright.weight`.
    pub path: String,
    /// How it may change.
    pub class: ParamClass,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Unit shown in the editor (`""` for dimensionless).
    pub unit: String,
    /// Whether only integers are accepted.
    pub integer: bool,
    /// Current value.
    pub value: f64,
    /// One-line description for tooltips.
    pub doc: String,
}

impl ParamSpec {
    /// Check that `value` is finite, in range and (if required) an integer.
    pub fn validate(&self, value: f64) -> Result<(), super::SessionError> {
        let in_range = value.is_finite() && value >= self.min && value <= self.max;
        let integral = !self.integer || value.fract() == 0.0;
        if in_range && integral {
            Ok(())
        } else {
            Err(super::SessionError::ParamOutOfRange {
                path: self.path.clone(),
                value,
                min: self.min,
                max: self.max,
                integer: self.integer,
            })
        }
    }
}
