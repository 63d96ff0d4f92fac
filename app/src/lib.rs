//! The workbench library behind the `mpcrl` binary: the headless session core, the wgpu renderer
//! (on-screen and off-screen) and the egui panels. The binary's `cmd/` modules are thin shells over
//! this and over the other workspace crates.
pub mod gui;
pub mod render;
pub mod replay;
pub mod rerun_sink;
pub mod session;
