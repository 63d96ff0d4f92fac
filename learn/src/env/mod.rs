//! Manager-based robot environments and tasks (mjlab semantics on `mpcrl-sim` and
//! `mpcrl-mpc`).
//!
//! - [`config`]: the typed [`config::TaskConfig`] tree and its validation;
//!   [`overrides`]: dotted command-line overrides applied before deserialisation.
//! - [`gait`], [`plan`], [`rewards`]: the gait clock and MPC schedule, stored plans with
//!   landmark sampling in plan and time-aligned modes, and the reward manager with every term.
pub mod commands;
pub mod config;
pub mod error;
pub mod gait;
pub mod manager_env;
pub mod math;
pub mod mirror;
pub mod mpc_term;
pub mod observations;
pub mod overrides;
pub mod params;
pub mod plan;
pub mod png;
pub mod rewards;
pub mod rng;
pub mod state;
pub mod tasks;
pub mod term_map;
pub mod train;
