//! Runs the PPO update benchmark (`learn/benches/ppo_update.rs`) as an example:
//! `cargo run --release -p mpcrl-learn --example ppo_update`.
include!("../benches/ppo_update.rs");
