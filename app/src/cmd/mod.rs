//! One module per area; each defines its clap arguments and a `run` returning the exit code.
//! Owners: `mpc` (mpc solve, bench mpc), `sim` (bench sim), `learn` (train, play, eval, export),
//! `recordings` (compare, inspect), `record` (record), `gui` (gui, render).
pub mod gui;
pub mod learn;
pub mod mpc;
pub mod record;
pub mod recordings;
pub mod sim;
