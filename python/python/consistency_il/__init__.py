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

from typing import Any, Mapping, Optional

from ._core import (
    Admitted,
    Calibration,
    LabelNoise,
    ResidualTally,
    calibrate,
    estimate_label_noise,
    AdmissionRule,
    AdmitAll,
    BlockReport,
    ConsensusRule,
    ConsistencyError,
    ConsistencyFilter,
    ConsistencyWarning,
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

def scale_actions(actions: Any, low: Any, high: Any) -> Any:
    """Actions scaled to [-1, 1] per dimension by the action bounds, ``2 (a - low) / (high - low) - 1``
    (float32): the unit of every action threshold of the consensus rule, and of :func:`calibrate`.
    Filter scaled actions with a calibrated rule, and :func:`unscale_actions` the labels it admits."""
    import numpy as np

    a = np.asarray(actions, dtype=np.float64)
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    return (2.0 * (a - lo) / (hi - lo) - 1.0).astype(np.float32)


def unscale_actions(scaled: Any, low: Any, high: Any) -> Any:
    """The inverse of :func:`scale_actions`: ``low + (u + 1) (high - low) / 2`` (float32)."""
    import numpy as np

    u = np.asarray(scaled, dtype=np.float64)
    lo, hi = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    return (lo + (u + 1.0) * (hi - lo) / 2.0).astype(np.float32)


class TransitionContexts:
    """Transition-aware contexts (the harness's ``transition_context_gain``; the recipe for recorded
    labels with occasional gross errors): each step's standardised observation followed by ``gain``
    times its standardised change over the step. A rollout's ``T + 1`` observations (the one after
    the last step too, as Gymnasium records them) give ``T`` context rows of ``2 C`` values, for
    ``filter_episode(..., contexts=tc.apply(observations))`` and ``seed_demo`` alike; encode them
    with ``ContextEncoder(tc.dim, ...)``.

    Build it with :meth:`fit` on the demos' observation arrays (one ``(T_i + 1, C)`` array per
    episode), or from two :class:`Standardizer` (of the observations, and of the standardised
    observations' change over a step). It pickles.
    """

    def __init__(self, state: Standardizer, change: Standardizer, gain: float = 2.0) -> None:
        gain = float(gain)
        if not (gain >= 0.0 and gain < float("inf")):
            raise ConsistencyError(f"gain must be a finite value >= 0, got {gain}")
        if state.dim != change.dim:
            raise ConsistencyError(
                f"the change standardizer has dimension {change.dim}, expected the observations' {state.dim}"
            )
        self.state, self.change, self.gain = state, change, gain

    @classmethod
    def fit(cls, observations: Any, gain: float = 2.0) -> "TransitionContexts":
        """Fit on a sequence of episodes' observation arrays, each ``(T_i + 1, C)``."""
        import numpy as np

        episodes = [_observations(o, f"observations[{i}]") for i, o in enumerate(observations)]
        if not episodes:
            raise ConsistencyError("observations: no episodes to fit on")
        dims = {o.shape[1] for o in episodes}
        if len(dims) > 1:
            raise ConsistencyError(f"observations: episodes have different dimensions {sorted(dims)}")
        state = Standardizer.fit(np.vstack(episodes))
        change = Standardizer.fit(np.vstack([np.diff(state.apply(o), axis=0) for o in episodes]))
        return cls(state, change, gain)

    @property
    def dim(self) -> int:
        """Context values per step, ``2 C``."""
        return 2 * self.state.dim

    def apply(self, observations: Any) -> Any:
        """The ``T`` context rows (float32, ``T x 2 C``) of an episode's ``T + 1`` observations."""
        import numpy as np

        o = _observations(observations, "observations")
        if o.shape[1] != self.state.dim:
            raise ConsistencyError(f"observations have {o.shape[1]} columns, expected {self.state.dim}")
        c = self.state.apply(o)
        change = self.change.apply(np.diff(c, axis=0)) * np.float32(self.gain)
        return np.hstack([c[:-1], change]).astype(np.float32)

    def __repr__(self) -> str:
        return f"TransitionContexts(dim={self.dim}, gain={self.gain:g})"


def _observations(rows: Any, name: str) -> Any:
    import numpy as np

    try:
        o = np.asarray(rows, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConsistencyError(f"{name} is not an array of numbers") from None
    if o.ndim != 2:
        raise ConsistencyError(f"{name} must be a 2-D array (observations, dim), got shape {o.shape}")
    if len(o) < 2:
        raise ConsistencyError(
            f"{name} has {len(o)} row(s): a transition needs T + 1 >= 2 observations (the one after the last step too)"
        )
    if not np.all(np.isfinite(o)):
        raise ConsistencyError(f"{name} has a non-finite value")
    return o.astype(np.float32)


_SETTINGS = ("admission", "rule", "consensus", "encoder", "capacity", "requery", "segment_len")


def filter_from_settings(
    settings: Mapping[str, Any], state_dim: int, action_dim: int, context_dim: Optional[int] = None
) -> ConsistencyFilter:
    """A :class:`ConsistencyFilter` from the settings of ``consistency-il filter`` (the names of its
    ``--config`` file and ``--set`` pairs), built as the service builds its filter.

    ``settings`` is a dict with any of ``admission`` (``"consensus"``, the default, ``"paper"``
    (``"consistency"`` is its earlier name), ``"similarity"``, ``"admit-all"``), ``rule`` and
    ``consensus`` (dicts of thresholds; a table of a rule not in use is refused, as the service
    refuses it), ``encoder``
    (``"context"``: a :class:`ContextEncoder` of the contexts with length scale sqrt(C);
    ``"mean-pool"``: a :class:`MeanPoolEncoder` of the states with action weight 0 and a constant
    component), ``capacity``, ``requery`` and ``segment_len``; unnamed settings keep the service's
    defaults. ``context_dim`` is C when episodes carry contexts (default: the state dimension).
    """
    unknown = set(settings) - set(_SETTINGS)
    if unknown:
        raise TypeError(f"unknown settings {sorted(unknown)} (known: {list(_SETTINGS)})")
    rule_cfg, consensus_cfg = dict(settings.get("rule", {})), dict(settings.get("consensus", {}))
    admission = settings.get("admission", "consensus")
    uses = {"paper": ("rule",), "consistency": ("rule",), "similarity": ("rule",), "consensus": ("consensus",)}
    for table in ("rule", "consensus"):
        if settings.get(table) and table not in uses.get(admission, ()):
            raise ConsistencyError(f"{table}: thresholds of a rule that is not in use (admission {admission!r}) would be ignored")
    if admission == "similarity" and set(rule_cfg) - {"tau_sim"}:
        raise ConsistencyError(f"rule.{sorted(set(rule_cfg) - {'tau_sim'})[0]}: the similarity gate reads rule.tau_sim only")
    if admission in ("paper", "consistency"):
        rule = ConsistencyRule(**rule_cfg)
    elif admission == "consensus":
        rule = ConsensusRule(**consensus_cfg)
    elif admission == "similarity":
        rule = SimilarityGate(ConsistencyRule(**rule_cfg).config["tau_sim"])
    elif admission == "admit-all":
        rule = AdmitAll()
    else:
        raise ConsistencyError(f"unknown admission {admission!r} (consensus, paper or consistency, similarity, admit-all)")
    encoder = settings.get("encoder", "context")
    c = context_dim or state_dim
    if encoder == "context":
        enc = ContextEncoder(c, float(c) ** 0.5)
    elif encoder == "mean-pool":
        enc = MeanPoolEncoder(state_dim, action_dim, action_weight=0.0, bias=1.0)
    else:
        raise ConsistencyError(f"encoder must be \"context\" or \"mean-pool\" for a filter, got {encoder!r}")
    return ConsistencyFilter(
        enc,
        rule,
        segment_len=settings.get("segment_len"),
        requery=settings.get("requery", "proposal"),
        capacity=settings.get("capacity"),
    )

__all__ = [
    "Admitted",
    "Calibration",
    "LabelNoise",
    "ResidualTally",
    "calibrate",
    "estimate_label_noise",
    "scale_actions",
    "TransitionContexts",
    "unscale_actions",
    "AdmissionRule",
    "AdmitAll",
    "BlockReport",
    "ConsensusRule",
    "ConsistencyError",
    "ConsistencyFilter",
    "ConsistencyWarning",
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
    "filter_from_settings",
]
