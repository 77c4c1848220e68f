//! `consistency_il._core`: the Python extension module over `consistency-core`.
//!
//! The Python-facing names follow the core: rules, encoders, a cosine memory, the episode-level
//! filter and its decisions. Arrays cross the boundary as numpy arrays (float32 rows); errors of the
//! core become `consistency_il.ConsistencyError` (a `ValueError`) carrying the core's message.
//! Retrieval and deciding run with the GIL released.

use pyo3::create_exception;
use pyo3::exceptions::{PyUserWarning, PyValueError};
use pyo3::prelude::*;

mod calibrate;
mod convert;
mod filter;
mod memory;
mod noise;
mod objects;
mod rules;

create_exception!(
    consistency_il,
    ConsistencyError,
    PyValueError,
    "An input or configuration the filter rejects; the message is the core's."
);

create_exception!(
    consistency_il,
    ConsistencyWarning,
    PyUserWarning,
    "A call the filter accepted but that was probably not meant: an empty memory, an oracle the \
     requery policy never calls, requery=\"expert\" without an oracle, takeovers shorter than \
     segment_len (admitted unfiltered)."
);

/// A core error as a Python exception.
pub(crate) fn core_err(e: consistency_core::Error) -> PyErr {
    ConsistencyError::new_err(e.to_string())
}

/// A caller mistake the binding detects before the core sees it.
pub(crate) fn input_err(message: impl Into<String>) -> PyErr {
    ConsistencyError::new_err(message.into())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ConsistencyError", m.py().get_type::<ConsistencyError>())?;
    m.add(
        "ConsistencyWarning",
        m.py().get_type::<ConsistencyWarning>(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<rules::PyAdmissionRule>()?;
    m.add_class::<rules::PyConsistencyRule>()?;
    m.add_class::<rules::PyConsensusRule>()?;
    m.add_class::<rules::PySimilarityGate>()?;
    m.add_class::<rules::PyAdmitAll>()?;
    m.add_class::<rules::PySegmentEncoder>()?;
    m.add_class::<rules::PyContextEncoder>()?;
    m.add_class::<rules::PyMeanPoolEncoder>()?;
    m.add_class::<rules::PyStandardizer>()?;
    m.add_class::<memory::PyCosineMemory>()?;
    m.add_class::<filter::PyConsistencyFilter>()?;
    m.add_class::<objects::PySegment>()?;
    m.add_class::<objects::PyNeighbour>()?;
    m.add_class::<objects::PyEvidence>()?;
    m.add_class::<objects::PyDecision>()?;
    m.add_class::<objects::PyAdmitted>()?;
    m.add_class::<objects::PyBlockReport>()?;
    m.add_class::<objects::PyFilterStats>()?;
    m.add_class::<objects::PyFilterOutput>()?;
    m.add_class::<calibrate::PyCalibration>()?;
    m.add_class::<noise::PyLabelNoise>()?;
    m.add_class::<noise::PyResidualTally>()?;
    m.add_function(wrap_pyfunction!(filter::expert_segments, m)?)?;
    m.add_function(wrap_pyfunction!(calibrate::calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(noise::estimate_label_noise, m)?)?;
    m.add_function(wrap_pyfunction!(rules::_rule_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(rules::_encoder_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(filter::_filter_from_json, m)?)?;
    Ok(())
}
