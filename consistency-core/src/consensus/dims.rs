//! Sets of action dimensions ([`ActionDims`]).

use crate::error::{Error, Result};
use crate::rule::l2;

/// A set of action dimensions, indices `0..ActionDims::CAPACITY` (see
/// [`ConsensusConfig::exempt_dims`](super::ConsensusConfig::exempt_dims)). With the `serde` feature it reads and writes as a list of
/// indices, e.g. `[3]`.
///
/// ```
/// use consistency_core::ActionDims;
/// let dims = ActionDims::from_indices([3, 1])?;
/// assert!(dims.contains(3) && !dims.contains(0));
/// assert_eq!(dims.iter().collect::<Vec<_>>(), vec![1, 3]);
/// assert!(ActionDims::from_indices([64]).is_err());
/// # Ok::<(), consistency_core::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ActionDims(pub(crate) u64);

impl ActionDims {
    /// The largest dimension count a set can index.
    pub const CAPACITY: usize = 64;

    /// The empty set.
    pub const fn none() -> Self {
        ActionDims(0)
    }

    /// The set of `indices` (duplicates allowed).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for an index ≥ [`ActionDims::CAPACITY`].
    pub fn from_indices(indices: impl IntoIterator<Item = usize>) -> Result<Self> {
        let mut bits = 0u64;
        for d in indices {
            if d >= Self::CAPACITY {
                return Err(Error::config(
                    "exempt_dims",
                    d,
                    "action dimension indices below 64",
                ));
            }
            bits |= 1 << d;
        }
        Ok(ActionDims(bits))
    }

    /// Whether dimension `d` is in the set.
    pub fn contains(self, d: usize) -> bool {
        d < Self::CAPACITY && self.0 & (1 << d) != 0
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }

    /// How many dimensions the set holds.
    pub fn len(&self) -> usize {
        self.0.count_ones() as usize
    }

    /// The indices, in increasing order (one step per index in the set, none for the empty set).
    pub fn iter(self) -> impl Iterator<Item = usize> {
        let mut bits = self.0;
        std::iter::from_fn(move || {
            (bits != 0).then(|| {
                let d = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                d
            })
        })
    }

    /// Dimensions of an `a_dim`-dimensional action outside the set.
    pub(crate) fn tested(self, a_dim: usize) -> usize {
        let below = if a_dim >= Self::CAPACITY {
            self.0
        } else {
            self.0 & ((1u64 << a_dim) - 1)
        };
        a_dim - below.count_ones() as usize
    }

    /// An error when the set names a dimension an `a_dim`-dimensional action does not have.
    pub(crate) fn check(self, a_dim: usize) -> Result<()> {
        match self.iter().find(|&d| d >= a_dim) {
            Some(d) => Err(Error::config(
                "exempt_dims",
                d,
                "dimensions the candidate's actions have",
            )),
            None => Ok(()),
        }
    }

    /// L2 distance of `a` and `b` over the dimensions outside the set (the whole distance when
    /// the set is empty, bit for bit).
    pub(crate) fn l2(self, a: &[f32], b: &[f32]) -> f32 {
        if self.is_empty() {
            return l2(a, b);
        }
        a.iter()
            .zip(b)
            .enumerate()
            .filter(|(d, _)| !self.contains(*d))
            .map(|(_, (&x, &y))| (f64::from(x) - f64::from(y)).powi(2))
            .sum::<f64>()
            .sqrt() as f32
    }
}

#[cfg(feature = "serde")]
impl serde::Serialize for ActionDims {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_seq(self.iter())
    }
}

#[cfg(feature = "serde")]
impl<'de> serde::Deserialize<'de> for ActionDims {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = <Vec<usize>>::deserialize(d)?;
        ActionDims::from_indices(v).map_err(serde::de::Error::custom)
    }
}
