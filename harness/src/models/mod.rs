//! Candle models of the learning stack: the bootstrap ensemble policy, the twin risk critic and the
//! LSTM segment encoder.
//!
//! All models run on Candle's CPU device in `f32`. Every weight is drawn from a caller-supplied
//! [`rand::rngs::StdRng`] (Candle's own CPU generator cannot be seeded), so the same seed gives
//! bit-identical weights and, with one thread, bit-identical training. Members of the ensemble and
//! the two critics are stored as stacked tensors (`[members, in, out]`) and evaluated with batched
//! matrix products, which is several times faster than separate networks for these small sizes.

mod adam;
mod critic;
mod ensemble;
mod init;
mod kernels;
mod lstm_encoder;
mod mlp;

pub use critic::{CriticConfig, QData, TwinCritic};
pub use ensemble::{EnsembleConfig, EnsembleOutput, EnsemblePolicy, RowLoss};
pub use lstm_encoder::{LstmEncoder, LstmEncoderConfig};

/// Errors of the models. Candle failures are wrapped; shape and data errors are structured.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// An error inside Candle.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
    /// An input has the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Dim {
        /// Which input.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// There is nothing to train on.
    #[error("{0}: no training data")]
    Empty(&'static str),
    /// An input contains NaN or an infinity.
    #[error("{0}: input is not finite")]
    NonFinite(&'static str),
    /// A configuration value is out of range.
    #[error("invalid model config: {0}")]
    Config(String),
}

/// Result alias for the models.
pub type Result<T> = std::result::Result<T, ModelError>;

pub(crate) fn check_len(what: &'static str, data: &[f32], expected: usize) -> Result<()> {
    if data.len() != expected {
        return Err(ModelError::Dim {
            what,
            expected,
            got: data.len(),
        });
    }
    if data.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFinite(what));
    }
    Ok(())
}
