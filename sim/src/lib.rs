//! mpcrl-sim: see sim/README.md (written with the crate).
