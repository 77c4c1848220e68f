//! Progress reports of a run, for progress bars.

/// What a run is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Recording bootstrap demonstrations.
    Demos,
    /// Pre-training the segment encoder.
    Encoder,
    /// Collecting online episodes with switching.
    Collect,
    /// Training policy and critic.
    Train,
    /// Robot-only evaluation.
    Evaluate,
    /// Finished.
    Done,
}

/// One progress report: the run is at `stage` of `iteration` (0 = bootstrap) out of
/// `iterations` (online iterations; the bar has `iterations + 1` ticks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProgressEvent {
    /// Current stage.
    pub stage: Stage,
    /// Current iteration (0 = bootstrap).
    pub iteration: usize,
    /// Number of online iterations of the run.
    pub iterations: usize,
    /// Latest robot-only evaluation success rate, if any.
    pub success_rate: Option<f64>,
}

impl ProgressEvent {
    /// Completed fraction in [0, 1] (iterations finished, counting evaluation as the end of one).
    pub fn fraction(&self) -> f64 {
        let done = match self.stage {
            Stage::Done => self.iterations + 1,
            Stage::Evaluate => self.iteration + 1,
            _ => self.iteration,
        };
        done as f64 / (self.iterations + 1) as f64
    }
}
