//! The consensus rule's noise tools: the label noise estimate of stored segments and the residual
//! tally of the noise-aware mode.

use crate::core_err;
use crate::memory::PyCosineMemory;
use crate::objects::{PyDecision, PyEvidence, PyFilterOutput, PySegment};
use consistency_core::{LabelNoise, ResidualTally, Segment, SegmentMemory};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;

/// Label noise estimated from pairs of stored steps (`estimate_label_noise`).
#[pyclass(module = "consistency_il", name = "LabelNoise", frozen)]
pub struct PyLabelNoise {
    inner: LabelNoise,
}

#[pymethods]
impl PyLabelNoise {
    /// Per-dimension label variance σ² (squared action units): the mean over the pairs of
    /// ‖y_j − y_k‖² / (2A). The consensus rule's `noise_demo_var`.
    #[getter]
    fn var(&self) -> f32 {
        self.inner.var
    }

    /// Pairs it was estimated from.
    #[getter]
    fn pairs(&self) -> usize {
        self.inner.pairs
    }

    fn __repr__(&self) -> String {
        format!(
            "LabelNoise(var={}, pairs={})",
            self.inner.var, self.inner.pairs
        )
    }
}

/// Estimates the per-dimension label noise σ² (for `ConsensusRule(noise_demo_var=...)`) of the
/// segments in `memory` (a `CosineMemory` or `ConsistencyFilter.memory`) or a list of `Segment`s,
/// from every pair of steps of *different* episodes whose contexts lie within `radius` (context
/// units; keep it small: any change of the expert's action within it inflates the estimate).
/// Actions are in the units given to the filter (scaled to [-1, 1] by the action bounds, if you
/// followed the calibration). Returns None when no pair is that close. Quadratic in the number of
/// steps.
#[pyfunction]
pub fn estimate_label_noise(
    py: Python<'_>,
    memory: &Bound<'_, PyAny>,
    radius: f32,
) -> PyResult<Option<PyLabelNoise>> {
    let segments: Vec<Segment> = if let Ok(m) = memory.cast::<PyCosineMemory>() {
        let m = m.borrow();
        m.inner
            .ids()
            .into_iter()
            .filter_map(|id| m.inner.get(id).cloned())
            .collect()
    } else if let Ok(list) = memory.extract::<Vec<PyRef<'_, PySegment>>>() {
        list.iter().map(|s| s.inner.clone()).collect()
    } else {
        return Err(PyTypeError::new_err(
            "estimate_label_noise takes a CosineMemory or a list of Segments",
        ));
    };
    let noise = py
        .detach(|| consistency_core::estimate_label_noise(&segments, radius))
        .map_err(core_err)?;
    Ok(noise.map(|inner| PyLabelNoise { inner }))
}

/// Residuals of the noise-aware consensus rule accumulated over decisions (e.g. the episodes of a
/// run): Σ‖a_t − c_t‖² against Σ V_t over every supported step seen. A `ratio` near what clean
/// feedback gives means the residuals are explained by the context; a larger one that the
/// feedback is noisier. Feed it each episode's output (`observe`) and open or close the block
/// gate between episodes (`ConsistencyFilter.set_noise_gate`). Decisions not made in the
/// noise-aware mode add nothing.
#[pyclass(module = "consistency_il", name = "ResidualTally")]
#[derive(Default)]
pub struct PyResidualTally {
    inner: ResidualTally,
}

#[pymethods]
impl PyResidualTally {
    /// An empty tally.
    #[new]
    fn new() -> Self {
        PyResidualTally::default()
    }

    /// Adds the supported steps of a `FilterOutput` (every block's decision), a `Decision` or an
    /// `Evidence`.
    fn observe(&mut self, item: &Bound<'_, PyAny>) -> PyResult<()> {
        if let Ok(out) = item.cast::<PyFilterOutput>() {
            for block in &out.get().inner.blocks {
                if let Some(d) = &block.decision {
                    self.inner.observe(d.evidence());
                }
            }
        } else if let Ok(d) = item.cast::<PyDecision>() {
            self.inner.observe(d.get().inner.evidence());
        } else if let Ok(e) = item.cast::<PyEvidence>() {
            self.inner.observe(&e.get().inner);
        } else {
            return Err(PyTypeError::new_err(format!(
                "observe takes a FilterOutput, a Decision or an Evidence, got {}",
                item.get_type().name()?
            )));
        }
        Ok(())
    }

    /// Σ residual² / Σ V, or None before any step with V > 0.
    #[getter]
    fn ratio(&self) -> Option<f64> {
        self.inner.ratio()
    }

    /// Σ ‖a_t − c_t‖² over the supported steps observed.
    #[getter]
    fn residual2(&self) -> f64 {
        self.inner.residual2
    }

    /// Σ V_t over the same steps.
    #[getter]
    fn expected(&self) -> f64 {
        self.inner.expected
    }

    /// Supported steps observed.
    #[getter]
    fn steps(&self) -> usize {
        self.inner.steps
    }

    fn __repr__(&self) -> String {
        format!(
            "ResidualTally(steps={}, ratio={})",
            self.inner.steps,
            self.inner
                .ratio()
                .map_or("None".into(), |r| format!("{r:.4}"))
        )
    }
}
