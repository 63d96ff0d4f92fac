//! mpcrl-learn: reinforcement learning for the workbench.
//!
//! - [`rl`]: the learning machinery that knows nothing about robots: the [`rl::vec_env::VecEnv`]
//!   contract, MLPs with hand-written backward passes, PPO (rsl_rl parity), rollout storage,
//!   checkpoints and ONNX export.
//! - [`env`]: manager-based robot environments on `mpcrl-sim` and `mpcrl-mpc`: observation,
//!   action, command (incl. the MPC command term), reward (incl. MPC landmark rewards),
//!   termination, event and curriculum managers, and the registered tasks.
pub mod env;
pub mod rl;
