//! mpcrl-mpc: see mpc/README.md (written with the crate).
