//! Context features: standardisation and an encoder that embeds a segment's context, never its
//! actions.

use crate::encoder::SegmentEncoder;
use crate::error::{check_finite, Error, Result};
use crate::segment::{mean_rows, Segment};

/// Per-dimension affine standardisation `(x − mean) / scale`, fitted on rows of context features.
///
/// Context distances in the [`ConsensusRule`](crate::ConsensusRule) are Euclidean, so every
/// dimension should be in comparable units; fit a `Standardizer` on the bootstrap demonstrations'
/// contexts and apply it to every context row before building segments.
///
/// ```
/// use consistency_core::Standardizer;
/// let s = Standardizer::fit(&[0.0, 10.0, 2.0, 30.0], 2)?;   // two rows of two values
/// assert_eq!(s.apply(&[1.0, 20.0])?, vec![0.0, 0.0]);
/// assert_eq!(s.apply(&[2.0, 30.0])?, vec![1.0, 1.0]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Standardizer {
    mean: Vec<f32>,
    scale: Vec<f32>,
}

impl Standardizer {
    /// Mean and standard deviation of each column of `rows` (flat, row-major, `dim` columns). A
    /// column whose deviation is below 1e-6 (a constant) gets scale 1.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for `dim` 0, [`Error::Empty`] without rows, [`Error::LengthMismatch`] when
    /// `rows` is not a whole number of rows, [`Error::NonFinite`].
    pub fn fit(rows: &[f32], dim: usize) -> Result<Self> {
        if dim == 0 {
            return Err(Error::ZeroDim {
                what: "context_dim",
            });
        }
        if rows.is_empty() {
            return Err(Error::Empty {
                what: "standardizer rows",
            });
        }
        if !rows.len().is_multiple_of(dim) {
            return Err(Error::LengthMismatch {
                what: "standardizer rows",
                expected: rows.len() / dim * dim + dim,
                got: rows.len(),
            });
        }
        check_finite("standardizer rows", rows)?;
        let n = (rows.len() / dim) as f64;
        let mean = mean_rows(rows, dim);
        let mut var = vec![0f64; dim];
        for row in rows.chunks_exact(dim) {
            for ((v, &x), &m) in var.iter_mut().zip(row).zip(&mean) {
                *v += (f64::from(x) - f64::from(m)).powi(2);
            }
        }
        let scale = var
            .into_iter()
            .map(|v| {
                let sd = (v / n).sqrt();
                if sd < 1e-6 {
                    1.0
                } else {
                    sd as f32
                }
            })
            .collect();
        Ok(Standardizer { mean, scale })
    }

    /// A standardizer with the given per-dimension mean and scale.
    ///
    /// # Errors
    /// [`Error::ZeroDim`] when empty, [`Error::LengthMismatch`] for different lengths,
    /// [`Error::InvalidConfig`] for a non-positive or non-finite scale or a non-finite mean.
    pub fn new(mean: Vec<f32>, scale: Vec<f32>) -> Result<Self> {
        if mean.is_empty() {
            return Err(Error::ZeroDim {
                what: "context_dim",
            });
        }
        if scale.len() != mean.len() {
            return Err(Error::LengthMismatch {
                what: "standardizer scale",
                expected: mean.len(),
                got: scale.len(),
            });
        }
        check_finite("standardizer mean", &mean)?;
        if let Some(&bad) = scale.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(Error::config("scale", bad, "finite values > 0"));
        }
        Ok(Standardizer { mean, scale })
    }

    /// Dimension C.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Per-dimension means.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }

    /// Per-dimension scales.
    pub fn scale(&self) -> &[f32] {
        &self.scale
    }

    /// One standardised row.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for a row of another length, [`Error::NonFinite`].
    pub fn apply(&self, row: &[f32]) -> Result<Vec<f32>> {
        let mut out = Vec::with_capacity(row.len());
        self.apply_into(row, &mut out)?;
        Ok(out)
    }

    /// Standardises every row of a flat buffer (rows × C), appending to `out`.
    ///
    /// # Errors
    /// As [`apply`](Standardizer::apply), for a buffer that is not a whole number of rows.
    pub fn apply_into(&self, rows: &[f32], out: &mut Vec<f32>) -> Result<()> {
        if !rows.len().is_multiple_of(self.dim()) {
            return Err(Error::DimensionMismatch {
                what: "context row",
                expected: self.dim(),
                got: rows.len() % self.dim(),
            });
        }
        check_finite("context row", rows)?;
        for row in rows.chunks_exact(self.dim()) {
            out.extend(
                row.iter()
                    .zip(&self.mean)
                    .zip(&self.scale)
                    .map(|((&x, &m), &s)| (x - m) / s),
            );
        }
        Ok(())
    }
}

/// A non-learned encoder of a segment's **context only**: its mean context row `x` (C values,
/// see [`Segment::context`]), scaled by `1/length_scale` and lifted onto the unit sphere by the
/// inverse stereographic projection `x ↦ (2x, |x|² − 1) / (|x|² + 1)` (D = C + 1).
///
/// The lift makes cosine similarity a monotone function of Euclidean distance for contexts of
/// similar norm: `cos = 1 − 2|x − y|² / ((1 + |x|²)(1 + |y|²))`, so a cosine memory retrieves the
/// segments nearest in context. The candidate's actions are never read, so a noisy label cannot
/// change which references it is compared with.
///
/// ```
/// use consistency_core::{ContextEncoder, Origin, Segment, SegmentEncoder, cosine_similarity};
/// let enc = ContextEncoder::new(1, 1.0)?;
/// let seg = |x: f32, a: f32| Segment::from_rows(&[vec![x]], &[vec![a]], &[0.0], Origin::default());
/// let (near, far) = (enc.encode(&seg(0.1, 1.0)?)?, enc.encode(&seg(2.0, 1.0)?)?);
/// let query = enc.encode(&seg(0.0, -1.0)?)?;          // the action does not matter
/// assert!(cosine_similarity(&query, &near)? > cosine_similarity(&query, &far)?);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ContextEncoder {
    context_dim: usize,
    length_scale: f32,
}

impl ContextEncoder {
    /// An encoder for contexts of `context_dim` values; `length_scale` (> 0) is the context
    /// distance at which the lift is most sensitive (√C for standardised contexts is a good start).
    ///
    /// # Errors
    /// [`Error::ZeroDim`] for `context_dim` 0, [`Error::InvalidConfig`] for a non-positive or
    /// non-finite `length_scale`.
    pub fn new(context_dim: usize, length_scale: f32) -> Result<Self> {
        if context_dim == 0 {
            return Err(Error::ZeroDim {
                what: "context_dim",
            });
        }
        if !(length_scale.is_finite() && length_scale > 0.0) {
            return Err(Error::config(
                "length_scale",
                length_scale,
                "a finite value > 0",
            ));
        }
        Ok(ContextEncoder {
            context_dim,
            length_scale,
        })
    }

    /// The context dimension C.
    pub fn context_dim(&self) -> usize {
        self.context_dim
    }

    /// The lift's length scale.
    pub fn length_scale(&self) -> f32 {
        self.length_scale
    }
}

impl SegmentEncoder for ContextEncoder {
    fn describe(&self) -> Option<String> {
        Some(format!(
            "context context_dim={} length_scale={}",
            self.context_dim, self.length_scale
        ))
    }

    fn dim(&self) -> usize {
        self.context_dim + 1
    }

    fn encode(&self, segment: &Segment) -> Result<Vec<f32>> {
        if segment.context_dim() != self.context_dim {
            return Err(Error::DimensionMismatch {
                what: "segment context",
                expected: self.context_dim,
                got: segment.context_dim(),
            });
        }
        let x: Vec<f64> = mean_rows(segment.contexts(), self.context_dim)
            .into_iter()
            .map(|v| f64::from(v) / f64::from(self.length_scale))
            .collect();
        let n2: f64 = x.iter().map(|v| v * v).sum();
        let denom = n2 + 1.0;
        let mut z: Vec<f32> = x.iter().map(|v| (2.0 * v / denom) as f32).collect();
        z.push(((n2 - 1.0) / denom) as f32);
        Ok(z)
    }
}
