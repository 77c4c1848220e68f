//! The crate's one error type.

use std::fmt;

/// Everything that can go wrong in `consistency-core`. Every fallible function returns this; no
/// function panics on caller input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A segment or episode with no steps.
    #[error("{what} has no steps")]
    Empty {
        /// What was empty ("segment", "episode", ...).
        what: &'static str,
    },
    /// A dimension that must be positive is zero.
    #[error("{what} must be at least 1")]
    ZeroDim {
        /// Which dimension.
        what: &'static str,
    },
    /// A flat buffer whose length is not the expected multiple, or two sequences of different lengths.
    #[error("{what}: expected {expected} values, got {got}")]
    LengthMismatch {
        /// Which buffer.
        what: &'static str,
        /// Expected number of values.
        expected: usize,
        /// Given number of values.
        got: usize,
    },
    /// Rows of different lengths.
    #[error("{what} row {row} has {got} values, expected {expected}")]
    RaggedRows {
        /// Which rows.
        what: &'static str,
        /// Index of the first offending row.
        row: usize,
        /// Expected row length (that of row 0).
        expected: usize,
        /// The offending row's length.
        got: usize,
    },
    /// A NaN or infinite value.
    #[error("{what} value at index {index} is not finite")]
    NonFinite {
        /// Which buffer.
        what: &'static str,
        /// Flat index of the offending value.
        index: usize,
    },
    /// A vector of the wrong dimension (embedding, state or action).
    #[error("{what} has dimension {got}, expected {expected}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// Expected dimension.
        expected: usize,
        /// Given dimension.
        got: usize,
    },
    /// An embedding whose norm is zero (cosine similarity is undefined).
    #[error("embedding has zero norm")]
    ZeroNorm,
    /// A configuration value outside its valid range.
    #[error("invalid config: {field} = {value} ({expected})")]
    InvalidConfig {
        /// Field name.
        field: &'static str,
        /// The given value, formatted.
        value: String,
        /// What was expected.
        expected: std::borrow::Cow<'static, str>,
    },
    /// A memory snapshot that is internally inconsistent.
    #[error("invalid memory snapshot: {0}")]
    InvalidSnapshot(String),
    /// An external encoder failed.
    #[error("encoder failed: {0}")]
    Encoder(String),
    /// A segment and a memory whose segments have different state or action dimensions.
    #[error("{what} dimension {got} does not match the memory's {expected}")]
    IncompatibleSegment {
        /// "state" or "action".
        what: &'static str,
        /// The memory's dimension.
        expected: usize,
        /// The candidate's dimension.
        got: usize,
    },
    /// A requery oracle returned actions of the wrong shape.
    #[error("requery oracle returned {got} action values, expected {expected} (L × A)")]
    BadRequery {
        /// Expected number of values (L × A).
        expected: usize,
        /// Returned number of values.
        got: usize,
    },
    /// A requery oracle returned a NaN or infinite action value.
    #[error(
        "requery oracle returned a non-finite value ({value}) at step {step}, action dimension {dim}"
    )]
    NonFiniteRequery {
        /// Step of the segment.
        step: usize,
        /// Action dimension.
        dim: usize,
        /// The value, formatted (`NaN`, `inf`, `-inf`).
        value: String,
    },
    /// An action outside the action bounds of a calibration.
    #[error(
        "episode {episode}, step {step}: action dimension {dim} is {value}, outside the bounds [{low}, {high}]"
    )]
    ActionOutOfBounds {
        /// Index of the episode in the input.
        episode: usize,
        /// Step in the episode.
        step: usize,
        /// Action dimension.
        dim: usize,
        /// The action value.
        value: f32,
        /// The dimension's lower bound.
        low: f32,
        /// The dimension's upper bound.
        high: f32,
    },
    /// A snapshot written by a filter with other settings than the one loading it.
    #[error("snapshot {what} mismatch: the snapshot was written with {snapshot}, this filter has {current}")]
    SnapshotMismatch {
        /// Which setting ("rule", "encoder", "segment length").
        what: &'static str,
        /// The snapshot's value, formatted.
        snapshot: String,
        /// The loading filter's value, formatted.
        current: String,
    },
}

impl Error {
    /// Wraps the failure of an external [`SegmentEncoder`](crate::SegmentEncoder) implementation.
    pub fn encoder(message: impl fmt::Display) -> Self {
        Error::Encoder(message.to_string())
    }

    pub(crate) fn config(
        field: &'static str,
        value: impl fmt::Display,
        expected: impl Into<std::borrow::Cow<'static, str>>,
    ) -> Self {
        Error::InvalidConfig {
            field,
            value: value.to_string(),
            expected: expected.into(),
        }
    }
}

/// `Result` with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// Returns the index of the first non-finite value, as an error naming `what`.
pub(crate) fn check_finite(what: &'static str, values: &[f32]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index }),
        None => Ok(()),
    }
}
