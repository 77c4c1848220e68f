"""Consistency-IL from Python: a consistency-aware filter for the expert labels of interactive
imitation learning (DAgger, HG-DAgger, ThriftyDAgger...).

After each episode, hand the filter the episode's states, actions and per-step "expert in control"
flags; it cuts each takeover into candidate segments, compares each with similar accepted segments
in its memory, and keeps, corrects, re-queries or discards it. Add the labels it returns to your
buffer instead of the raw ones::

    import numpy as np
    import consistency_il as cil

    f = cil.ConsistencyFilter(cil.ContextEncoder(2, 1.4), cil.ConsensusRule(), segment_len=8)
    f.seed_demo(demo_states, demo_actions)
    out = f.filter_episode(states, actions, expert_flags)
    buffer_states.append(states[out.indices]); buffer_actions.append(out.actions)

The binding is a thin layer over the Rust crate ``consistency-core``: same rules, same decisions
(checked against the Rust API in the test suite), same names. Arrays are float32 numpy arrays in
rows (steps × dim); anything array-like is accepted on input. Errors of the core raise
:class:`ConsistencyError` (a ``ValueError``) with the core's message. ``consistency_il.client``
talks to the ``consistency-il filter`` JSON Lines service instead, for a subprocess setup.
"""

from ._core import (
    Admitted,
    AdmissionRule,
    AdmitAll,
    BlockReport,
    ConsensusRule,
    ConsistencyError,
    ConsistencyFilter,
    ConsistencyRule,
    ContextEncoder,
    CosineMemory,
    Decision,
    Evidence,
    FilterOutput,
    FilterStats,
    MeanPoolEncoder,
    Neighbour,
    Segment,
    SegmentEncoder,
    SimilarityGate,
    Standardizer,
    __version__,
    expert_segments,
)

__all__ = [
    "Admitted",
    "AdmissionRule",
    "AdmitAll",
    "BlockReport",
    "ConsensusRule",
    "ConsistencyError",
    "ConsistencyFilter",
    "ConsistencyRule",
    "ContextEncoder",
    "CosineMemory",
    "Decision",
    "Evidence",
    "FilterOutput",
    "FilterStats",
    "MeanPoolEncoder",
    "Neighbour",
    "Segment",
    "SegmentEncoder",
    "SimilarityGate",
    "Standardizer",
    "__version__",
    "expert_segments",
]
