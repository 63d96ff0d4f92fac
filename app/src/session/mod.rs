//! The headless session core: owns the env, trainer and recorder; applies commands at step boundaries.
