//! Robot-agnostic RL: the vectorised-env contract, networks, PPO, storage, checkpoints, export.
pub mod vec_env;
