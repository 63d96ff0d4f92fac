//! Robot-agnostic RL: the vectorised-env contract, networks, PPO, storage, checkpoints, export.
pub mod checkpoint;
pub mod classic;
pub mod config;
pub mod error;
pub mod nn;
pub mod normalizer;
pub mod onnx;
pub mod ppo;
pub mod rng;
pub mod runner;
pub mod storage;
pub mod symmetry;
pub mod vec_env;
