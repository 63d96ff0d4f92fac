//! [`super::RerunSink`] in a build without the `rerun` cargo feature: the same API; opening
//! reports once that rerun was not built in, and every later call does nothing.
use mpcrl_learn::env::manager_env::{StepHook, StepView};

use super::{RerunOptions, RerunSinkError};

/// A sink that logs nothing (this build has no rerun SDK).
#[derive(Debug, Clone)]
pub struct RerunSink {
    target: String,
}

impl RerunSink {
    /// Always [`RerunSinkError::NotBuilt`].
    pub fn try_open(options: &RerunOptions) -> Result<Self, RerunSinkError> {
        Err(RerunSinkError::NotBuilt {
            target: options.target.to_string(),
        })
    }

    /// Reports once on stderr that rerun is not built in and returns an inert sink.
    pub fn open(options: &RerunOptions) -> Self {
        let target = options.target.to_string();
        let e = RerunSinkError::NotBuilt {
            target: target.clone(),
        };
        eprintln!("warning: rerun: {e}; rerun logging is off, the run goes on");
        Self { target }
    }

    /// A hook that does nothing.
    pub fn hook(&self) -> RerunHook {
        RerunHook
    }

    /// Always false.
    pub fn is_active(&self) -> bool {
        false
    }

    /// The target that was asked for.
    pub fn target(&self) -> String {
        self.target.clone()
    }

    /// The not-built message.
    pub fn error(&self) -> Option<String> {
        Some(self.not_built().to_string())
    }

    /// Does nothing.
    pub fn log_iteration_scalars(
        &self,
        _iteration: u64,
        _global_step: u64,
        _scalars: &[(String, f64)],
    ) {
    }

    /// Does nothing.
    pub fn log_iteration(&self, _global_step: u64, _metrics: &mpcrl_recordings::IterationMetrics) {}

    /// Does nothing.
    pub fn log_event(&self, _global_step: u64, _text: &str) {}

    /// Always [`RerunSinkError::NotBuilt`].
    pub fn finish(&self) -> Result<(), RerunSinkError> {
        Err(self.not_built())
    }

    fn not_built(&self) -> RerunSinkError {
        RerunSinkError::NotBuilt {
            target: self.target.clone(),
        }
    }
}

/// The do-nothing [`StepHook`].
#[derive(Debug)]
pub struct RerunHook;

impl StepHook for RerunHook {
    fn post_step(&mut self, _view: &StepView<'_>) {}
}
