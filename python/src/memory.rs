//! The cosine memory of accepted segments, and its snapshots (the core's `MemorySnapshot` as JSON:
//! the same file the `filter` service's `save`/`load` ops write and read).

use crate::convert::{vector, Steps};
use crate::objects::PySegment;
use crate::{core_err, input_err};
use consistency_core::{CosineMemory, MemorySnapshot, Origin, SegmentId, SegmentMemory};
use numpy::PyArray1;
use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use std::path::PathBuf;

/// The memory as snapshot JSON.
pub(crate) fn snapshot_json(memory: &CosineMemory) -> PyResult<String> {
    serde_json::to_string(&MemorySnapshot::from(memory)).map_err(|e| input_err(e.to_string()))
}

/// A memory from snapshot JSON (re-validated by the core).
pub(crate) fn from_snapshot_json(text: &str) -> PyResult<CosineMemory> {
    let snapshot: MemorySnapshot = serde_json::from_str(text)
        .map_err(|e| input_err(format!("invalid memory snapshot: {e}")))?;
    CosineMemory::try_from(snapshot).map_err(core_err)
}

pub(crate) fn write_file(py: Python<'_>, path: PathBuf, text: String) -> PyResult<()> {
    py.detach(|| std::fs::write(&path, text))
        .map_err(|e| PyOSError::new_err(format!("writing {}: {e}", path.display())))
}

pub(crate) fn read_file(py: Python<'_>, path: PathBuf) -> PyResult<String> {
    py.detach(|| std::fs::read_to_string(&path)).map_err(|e| {
        let message = format!("reading {}: {e}", path.display());
        match e.kind() {
            std::io::ErrorKind::NotFound => pyo3::exceptions::PyFileNotFoundError::new_err(message),
            _ => PyOSError::new_err(message),
        }
    })
}

/// Accepted segments with their embeddings, answering top-k cosine-similarity queries (highest
/// first, ties by lower id). With a `capacity`, inserting into a full memory evicts the oldest.
#[pyclass(module = "consistency_il", name = "CosineMemory")]
#[derive(Clone)]
pub struct PyCosineMemory {
    pub(crate) inner: CosineMemory,
}

#[pymethods]
impl PyCosineMemory {
    /// An empty memory for embeddings of dimension `dim`, unbounded or holding at most `capacity`.
    #[new]
    #[pyo3(signature = (dim, capacity=None))]
    fn new(dim: usize, capacity: Option<usize>) -> PyResult<Self> {
        let inner = match capacity {
            Some(c) => CosineMemory::with_capacity(dim, c),
            None => CosineMemory::new(dim),
        }
        .map_err(core_err)?;
        Ok(PyCosineMemory { inner })
    }

    /// Stores a segment (`states` L × S, `actions` L × A) with its `embedding` (D) and returns its
    /// id (ids increase by one per insertion and are never reused).
    #[pyo3(signature = (states, actions, embedding, rewards=None, contexts=None, episode=0, start=0, source="bootstrap"))]
    #[allow(clippy::too_many_arguments)]
    fn insert(
        &mut self,
        states: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        embedding: &Bound<'_, PyAny>,
        rewards: Option<&Bound<'_, PyAny>>,
        contexts: Option<&Bound<'_, PyAny>>,
        episode: u64,
        start: usize,
        source: &str,
    ) -> PyResult<u64> {
        let origin = Origin {
            episode,
            start,
            source: crate::convert::source(source)?,
        };
        let seg = Steps::read(states, actions, rewards, contexts)?.segment(origin)?;
        let z = vector(embedding, "embedding")?;
        Ok(self.inner.insert(seg, &z).map_err(core_err)?.0)
    }

    /// The `min(k, len)` stored segments most similar to `query`, as `(id, similarity)` pairs,
    /// highest similarity first, ties by lower id. The GIL is released while scanning.
    fn top_k(
        &self,
        py: Python<'_>,
        query: &Bound<'_, PyAny>,
        k: usize,
    ) -> PyResult<Vec<(u64, f32)>> {
        let q = vector(query, "query")?;
        let memory = &self.inner;
        let hits = py.detach(|| memory.top_k(&q, k)).map_err(core_err)?;
        Ok(hits.into_iter().map(|(id, s)| (id.0, s)).collect())
    }

    /// The stored segment with this id, or None when it is not (or no longer) stored.
    fn get(&self, id: u64) -> Option<PySegment> {
        self.inner
            .get(SegmentId(id))
            .map(|s| PySegment { inner: s.clone() })
    }

    /// The stored unit-norm embedding of `id`, or None.
    fn embedding<'py>(&self, py: Python<'py>, id: u64) -> Option<Bound<'py, PyArray1<f32>>> {
        self.inner
            .embedding(SegmentId(id))
            .map(|z| PyArray1::from_slice(py, z))
    }

    /// Ids of the stored segments, oldest first.
    fn ids(&self) -> Vec<u64> {
        self.inner.ids().into_iter().map(|i| i.0).collect()
    }

    /// Embedding dimension D.
    #[getter]
    fn dim(&self) -> usize {
        self.inner.dim()
    }

    /// The capacity, or None when unbounded.
    #[getter]
    fn capacity(&self) -> Option<usize> {
        self.inner.capacity()
    }

    /// The memory as snapshot JSON (the core's `MemorySnapshot`).
    fn to_json(&self) -> PyResult<String> {
        snapshot_json(&self.inner)
    }

    /// A memory from snapshot JSON; everything is re-validated.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        Ok(PyCosineMemory {
            inner: from_snapshot_json(text)?,
        })
    }

    /// Writes the snapshot JSON to `path`.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        write_file(py, path, snapshot_json(&self.inner)?)
    }

    /// Reads a memory from a snapshot file written by `save` (or by the `filter` service's
    /// `save` op).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        PyCosineMemory::from_json(&read_file(py, path)?)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __eq__(&self, other: &Self) -> bool {
        self.inner == other.inner
    }

    /// Pickling and `copy.deepcopy`: `CosineMemory.from_json(snapshot JSON)`.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String,))> {
        Ok((
            slf.get_type().getattr("from_json")?,
            (snapshot_json(&slf.borrow().inner)?,),
        ))
    }

    fn __repr__(&self) -> String {
        format!(
            "CosineMemory(dim={}, len={}, capacity={})",
            self.inner.dim(),
            self.inner.len(),
            self.inner
                .capacity()
                .map_or("None".into(), |c| c.to_string())
        )
    }
}
