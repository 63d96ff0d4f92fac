//! mpcrl-recordings: see recordings/README.md (written with the crate).
