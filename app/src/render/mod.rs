//! Off-screen and on-screen wgpu renderer of primitive scenes.
