//! Means with percentile-bootstrap confidence intervals, in plain Rust.
//!
//! Resampling is over runs (each run contributes one value), [`RESAMPLES`] resamples, a fixed seed:
//! the same values always give the same interval.
//!
//! ```
//! use harness::experiment::report::stats::summarize;
//! let s = summarize(&[0.2, 0.4, 0.6]).unwrap();
//! assert_eq!(s.n, 3);
//! assert!((s.mean - 0.4).abs() < 1e-12);
//! assert!(s.lo <= s.mean && s.mean <= s.hi);
//! assert!(s.lo >= 0.2 && s.hi <= 0.6);
//! ```

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::Serialize;

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// Seed of the bootstrap generator.
pub const SEED: u64 = 0x0C0D_5EED;
/// Confidence level of the intervals.
pub const LEVEL: f64 = 0.95;

/// A mean with its 95% percentile-bootstrap confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of runs (values) behind the estimate.
    pub n: usize,
    /// The estimate (mean, or difference of means).
    pub mean: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
}

impl Summary {
    /// A published value (the paper's) as a summary without an interval: `n` = 0, `lo` = `hi` = the value.
    pub fn published(value: f64) -> Summary {
        Summary {
            n: 0,
            mean: value,
            lo: value,
            hi: value,
        }
    }
}

/// The `q`-quantile (0 ≤ q ≤ 1) of sorted values, linearly interpolated. `None` if empty.
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = pos - lo as f64;
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * frac)
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

/// Bootstraps a statistic of several independent groups: each resample draws every group with
/// replacement (same size), takes each group's mean and applies `stat` to the vector of means.
/// Non-finite values are dropped first. `None` if any group is empty after that.
pub fn bootstrap(
    groups: &[&[f64]],
    stat: impl Fn(&[f64]) -> f64,
    resamples: usize,
    seed: u64,
) -> Option<Summary> {
    let clean: Vec<Vec<f64>> = groups
        .iter()
        .map(|g| g.iter().copied().filter(|v| v.is_finite()).collect())
        .collect();
    if clean.is_empty() || clean.iter().any(|g| g.is_empty()) {
        return None;
    }
    let means: Vec<f64> = clean.iter().map(|g| mean(g)).collect();
    let estimate = stat(&means);
    let mut rng = StdRng::seed_from_u64(seed);
    let mut stats = Vec::with_capacity(resamples.max(1));
    let mut buf = vec![0.0; clean.len()];
    for _ in 0..resamples.max(1) {
        for (m, g) in buf.iter_mut().zip(&clean) {
            let mut s = 0.0;
            for _ in 0..g.len() {
                s += g[rng.random_range(0..g.len())];
            }
            *m = s / g.len() as f64;
        }
        stats.push(stat(&buf));
    }
    stats.sort_by(f64::total_cmp);
    let alpha = (1.0 - LEVEL) / 2.0;
    let lo = quantile(&stats, alpha)?;
    let hi = quantile(&stats, 1.0 - alpha)?;
    Some(Summary {
        n: clean.iter().map(Vec::len).sum(),
        mean: estimate,
        lo,
        hi,
    })
}

/// Mean of `values` with its 95% bootstrap interval. `None` if there is no finite value.
pub fn summarize(values: &[f64]) -> Option<Summary> {
    bootstrap(&[values], |m| m[0], RESAMPLES, SEED)
}

/// `mean(a) − mean(b)` with its 95% bootstrap interval (groups resampled independently).
pub fn difference(a: &[f64], b: &[f64]) -> Option<Summary> {
    bootstrap(&[a, b], |m| m[0] - m[1], RESAMPLES, SEED)
}
