//! Segment encoders: segments → fixed-dimension embeddings.

use crate::error::{Error, Result};
use crate::segment::{mean_rows, Segment};

/// Maps segments to fixed-dimension embeddings, compared by cosine similarity in a
/// [`SegmentMemory`](crate::SegmentMemory).
///
/// Implement [`dim`](SegmentEncoder::dim) and [`encode`](SegmentEncoder::encode); override
/// [`encode_batch`](SegmentEncoder::encode_batch) when batching is cheaper (a neural encoder).
/// Implementations return [`Error::encoder`] for their own failures.
pub trait SegmentEncoder {
    /// Embedding dimension D.
    fn dim(&self) -> usize;

    /// Encodes one segment into D values.
    ///
    /// # Errors
    /// Implementation-specific: wrong state/action dimension, a failing model...
    fn encode(&self, segment: &Segment) -> Result<Vec<f32>>;

    /// Encodes several segments; the default calls [`encode`](SegmentEncoder::encode) one by one.
    ///
    /// # Errors
    /// The first error of any segment.
    fn encode_batch(&self, segments: &[Segment]) -> Result<Vec<Vec<f32>>> {
        segments.iter().map(|s| self.encode(s)).collect()
    }

    /// A canonical description of the encoder and its settings, recorded in filter snapshots and
    /// compared on load ([`ConsistencyFilter::load_snapshot`](crate::ConsistencyFilter::load_snapshot)):
    /// embeddings of another encoder are not comparable. The default, `None`, is not checked.
    fn describe(&self) -> Option<String> {
        None
    }
}

impl<T: SegmentEncoder + ?Sized> SegmentEncoder for &T {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn encode(&self, segment: &Segment) -> Result<Vec<f32>> {
        (**self).encode(segment)
    }
    fn encode_batch(&self, segments: &[Segment]) -> Result<Vec<Vec<f32>>> {
        (**self).encode_batch(segments)
    }
    fn describe(&self) -> Option<String> {
        (**self).describe()
    }
}

impl<T: SegmentEncoder + ?Sized> SegmentEncoder for Box<T> {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn encode(&self, segment: &Segment) -> Result<Vec<f32>> {
        (**self).encode(segment)
    }
    fn encode_batch(&self, segments: &[Segment]) -> Result<Vec<Vec<f32>>> {
        (**self).encode_batch(segments)
    }
    fn describe(&self) -> Option<String> {
        (**self).describe()
    }
}

/// A non-learned encoder: the mean state and the mean action over the segment, concatenated
/// (D = S + A), each optionally scaled.
///
/// Usable in tests and by systems without a neural network. Because cosine similarity ignores
/// scale, the `action_weight` sets how much the actions count against the states; 0 encodes the
/// context (states) only, which is what the consistency rule compares actions *within*.
///
/// ```
/// use consistency_core::{MeanPoolEncoder, Origin, Segment, SegmentEncoder};
/// let enc = MeanPoolEncoder::new(2, 1);
/// let seg = Segment::from_rows(&[vec![1.0, 0.0], vec![3.0, 0.0]], &[vec![0.5], vec![0.5]], &[0.0, 0.0], Origin::default())?;
/// assert_eq!(enc.encode(&seg)?, vec![2.0, 0.0, 0.5]);
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct MeanPoolEncoder {
    state_dim: usize,
    action_dim: usize,
    action_weight: f32,
    bias: f32,
}

impl MeanPoolEncoder {
    /// An encoder for segments with `state_dim` state and `action_dim` action values, action weight 1.
    pub fn new(state_dim: usize, action_dim: usize) -> Self {
        MeanPoolEncoder {
            state_dim,
            action_dim,
            action_weight: 1.0,
            bias: 0.0,
        }
    }

    /// Sets the weight of the mean action in the embedding (0 = states only). Non-finite or negative
    /// weights are rejected.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a negative or non-finite weight.
    pub fn with_action_weight(mut self, weight: f32) -> Result<Self> {
        if !(weight.is_finite() && weight >= 0.0) {
            return Err(Error::config("action_weight", weight, "a finite value ≥ 0"));
        }
        self.action_weight = weight;
        Ok(self)
    }

    /// Appends one constant component `bias` to every embedding (D = S + A + 1), so that an
    /// all-zero segment still has a non-zero embedding.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a non-finite bias.
    pub fn with_bias(mut self, bias: f32) -> Result<Self> {
        if !bias.is_finite() {
            return Err(Error::config("bias", bias, "a finite value"));
        }
        self.bias = bias;
        Ok(self)
    }
}

impl SegmentEncoder for MeanPoolEncoder {
    fn describe(&self) -> Option<String> {
        Some(format!(
            "mean-pool state_dim={} action_dim={} action_weight={} bias={}",
            self.state_dim, self.action_dim, self.action_weight, self.bias
        ))
    }

    fn dim(&self) -> usize {
        self.state_dim + self.action_dim + usize::from(self.bias != 0.0)
    }

    fn encode(&self, segment: &Segment) -> Result<Vec<f32>> {
        if segment.state_dim() != self.state_dim {
            return Err(Error::DimensionMismatch {
                what: "segment state",
                expected: self.state_dim,
                got: segment.state_dim(),
            });
        }
        if segment.action_dim() != self.action_dim {
            return Err(Error::DimensionMismatch {
                what: "segment action",
                expected: self.action_dim,
                got: segment.action_dim(),
            });
        }
        let mut z = mean_rows(segment.states(), self.state_dim);
        z.extend(
            mean_rows(segment.actions(), self.action_dim)
                .into_iter()
                .map(|a| a * self.action_weight),
        );
        if self.bias != 0.0 {
            z.push(self.bias);
        }
        Ok(z)
    }
}
