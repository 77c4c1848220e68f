"""Type stubs of the extension module (consistency_il._core)."""

from os import PathLike
from typing import Any, Callable, Dict, List, Literal, Optional, Sequence, Tuple, Union, final

from typing_extensions import disjoint_base

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "ConsistencyError",
    "ConsistencyWarning",
    "__version__",
    "AdmissionRule",
    "ConsistencyRule",
    "ConsensusRule",
    "SimilarityGate",
    "AdmitAll",
    "SegmentEncoder",
    "ContextEncoder",
    "MeanPoolEncoder",
    "Standardizer",
    "CosineMemory",
    "ConsistencyFilter",
    "Segment",
    "Neighbour",
    "Evidence",
    "Decision",
    "Admitted",
    "BlockReport",
    "FilterStats",
    "FilterOutput",
    "Calibration",
    "LabelNoise",
    "ResidualTally",
    "expert_segments",
    "calibrate",
    "estimate_label_noise",
    "_rule_from_json",
    "_encoder_from_json",
    "_filter_from_json",
]

_ArrayLike = npt.ArrayLike
_F32Rows = npt.NDArray[np.float32]  # (steps, dim)
_F32 = npt.NDArray[np.float32]  # (steps,)
_Path = Union[str, "PathLike[str]"]
_RequeryName = Literal["proposal", "expert", "drop"]
_Oracle = Callable[["Segment", _F32Rows], Optional[_ArrayLike]]

class ConsistencyError(ValueError):
    """An input or configuration the filter rejects; the message is the core's."""

class ConsistencyWarning(UserWarning):
    """A call the filter accepted but that was probably not meant."""

@final
class Segment:
    """A block of steps stored in memory or handed to a requery oracle."""

    @property
    def states(self) -> _F32Rows: ...
    @property
    def actions(self) -> _F32Rows: ...
    @property
    def rewards(self) -> _F32: ...
    @property
    def contexts(self) -> _F32Rows: ...
    @property
    def has_contexts(self) -> bool: ...
    @property
    def episode(self) -> int: ...
    @property
    def start(self) -> int: ...
    @property
    def source(self) -> Literal["bootstrap", "online"]: ...
    @property
    def admission(self) -> Literal["unfiltered", "kept", "corrected", "substituted", "relabelled"]: ...
    def __len__(self) -> int: ...

@final
class Neighbour:
    id: int
    similarity: float
    action_gap: float
    reward_gap: float
    conflicting: bool

@final
class Evidence:
    @property
    def max_similarity(self) -> Optional[float]: ...
    @property
    def neighbours(self) -> List[Neighbour]: ...
    @property
    def conflict_fraction(self) -> float: ...
    @property
    def reference(self) -> Optional[int]: ...
    @property
    def step_gaps(self) -> _F32: ...
    @property
    def step_support(self) -> npt.NDArray[np.uint32]: ...
    @property
    def step_thresholds(self) -> _F32: ...
    @property
    def step_expected(self) -> _F32: ...
    @property
    def step_weights(self) -> _F32: ...
    @property
    def consensus(self) -> _F32Rows: ...
    def to_dict(self) -> Dict[str, Any]: ...

@final
class Decision:
    @property
    def kind(self) -> Literal["keep", "discard", "correct", "requery"]: ...
    @property
    def reason(self) -> Optional[str]: ...
    @property
    def evidence(self) -> Evidence: ...
    @property
    def steps(self) -> Optional[List[int]]: ...
    @property
    def replacement(self) -> Optional[_F32Rows]: ...
    @property
    def outliers(self) -> Optional[List[int]]: ...
    @property
    def proposal(self) -> Optional[_F32Rows]: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def __eq__(self, other: object, /) -> bool: ...

_Outcome = Literal[
    "kept", "corrected", "requery_substituted", "requery_answered", "requery_dropped", "discarded", "passed_through"
]

@final
class Admitted:
    @property
    def decision(self) -> Decision: ...
    @property
    def outcome(self) -> _Outcome: ...
    @property
    def actions(self) -> Optional[_F32Rows]: ...
    @property
    def changed(self) -> npt.NDArray[np.bool_]: ...
    @property
    def stored_as(self) -> Optional[int]: ...

@final
class BlockReport:
    @property
    def start(self) -> int: ...
    @property
    def len(self) -> int: ...
    @property
    def decision(self) -> Optional[Decision]: ...
    @property
    def outcome(self) -> _Outcome: ...
    @property
    def stored_as(self) -> Optional[int]: ...

@final
class FilterStats:
    @property
    def kept(self) -> int: ...
    @property
    def corrected(self) -> int: ...
    @property
    def requeried(self) -> int: ...
    @property
    def discarded(self) -> int: ...
    @property
    def passed_through(self) -> int: ...
    @property
    def steps_changed(self) -> int: ...
    @property
    def requery_dropped(self) -> int: ...
    @property
    def requery_expert_steps(self) -> int: ...
    def to_dict(self) -> Dict[str, int]: ...

@final
class FilterOutput:
    @property
    def indices(self) -> npt.NDArray[np.int64]: ...
    @property
    def actions(self) -> _F32Rows: ...
    @property
    def changed(self) -> npt.NDArray[np.bool_]: ...
    @property
    def blocks(self) -> List[BlockReport]: ...
    @property
    def stats(self) -> FilterStats: ...
    @property
    def diagnostics(self) -> List[Dict[str, Any]]: ...
    def to_dict(self) -> Dict[str, Any]: ...
    def __len__(self) -> int: ...

@final
class CosineMemory:
    def __new__(cls, dim: int, capacity: Optional[int] = None) -> CosineMemory: ...
    def insert(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        embedding: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
        episode: int = 0,
        start: int = 0,
        source: Literal["bootstrap", "online"] = "bootstrap",
    ) -> int: ...
    def top_k(self, query: _ArrayLike, k: int) -> List[Tuple[int, float]]: ...
    def get(self, id: int) -> Optional[Segment]: ...
    def embedding(self, id: int) -> Optional[_F32]: ...
    def ids(self) -> List[int]: ...
    @property
    def dim(self) -> int: ...
    @property
    def capacity(self) -> Optional[int]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> "CosineMemory": ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "CosineMemory": ...
    def __len__(self) -> int: ...
    def __eq__(self, other: object, /) -> bool: ...

@disjoint_base
class AdmissionRule:
    def decide(
        self,
        memory: CosineMemory,
        states: _ArrayLike,
        actions: _ArrayLike,
        embedding: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
    ) -> Decision: ...
    @property
    def config(self) -> Dict[str, Any]: ...

@final
class ConsistencyRule(AdmissionRule):
    def __new__(
        cls,
        *,
        tau_sim: float = ...,
        tau_a: float = ...,
        tau_frac: float = ...,
        k: int = ...,
        rho: float = ...,
        tau_r: Optional[float] = ...,
    ) -> ConsistencyRule: ...

@final
class ConsensusRule(AdmissionRule):
    def __new__(
        cls,
        *,
        k_segments: int = ...,
        tau_sim: float = ...,
        k_steps: int = ...,
        radius: float = ...,
        min_support: int = ...,
        z: float = ...,
        tau_floor: float = ...,
        tau_a: Optional[float] = ...,
        chunk_frac: float = ...,
        chunk_support: int = ...,
        min_agree: int = ...,
        ridge: Optional[float] = ...,
        noise_kappa: float = ...,
        noise_min_weight: float = ...,
        noise_demo_var: float = ...,
        noise_gate: float = ...,
        exempt_dims: Sequence[int] = ...,
    ) -> ConsensusRule: ...
    @staticmethod
    def preset(name: str) -> ConsensusRule: ...

@final
class SimilarityGate(AdmissionRule):
    def __new__(cls, tau_sim: float) -> SimilarityGate: ...

@final
class AdmitAll(AdmissionRule):
    def __new__(cls) -> AdmitAll: ...

@disjoint_base
class SegmentEncoder:
    @property
    def dim(self) -> int: ...
    def encode(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
    ) -> _F32: ...

@final
class ContextEncoder(SegmentEncoder):
    def __new__(cls, context_dim: int, length_scale: float) -> ContextEncoder: ...

@final
class MeanPoolEncoder(SegmentEncoder):
    def __new__(cls, state_dim: int, action_dim: int, action_weight: float = 1.0, bias: float = 0.0) -> MeanPoolEncoder: ...

@final
class Standardizer:
    def __new__(cls, mean: _ArrayLike, scale: _ArrayLike) -> Standardizer: ...
    @staticmethod
    def fit(rows: _ArrayLike) -> "Standardizer": ...
    def apply(self, rows: _ArrayLike) -> _F32Rows: ...
    @property
    def mean(self) -> _F32: ...
    @property
    def scale(self) -> _F32: ...
    @property
    def dim(self) -> int: ...

@final
class ConsistencyFilter:
    def __new__(
        cls,
        encoder: SegmentEncoder,
        rule: AdmissionRule,
        segment_len: Optional[int] = None,
        requery: _RequeryName = "proposal",
        capacity: Optional[int] = None,
        memory: Optional[CosineMemory] = None,
    ) -> ConsistencyFilter: ...
    def seed_demo(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
        episode: int = 0,
    ) -> int: ...
    def seed_segment(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
        episode: int = 0,
        start: int = 0,
    ) -> int: ...
    def filter_episode(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        expert: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
        oracle: Optional[_Oracle] = None,
        episode: int = 0,
    ) -> FilterOutput: ...
    def admit(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
        oracle: Optional[_Oracle] = None,
        episode: int = 0,
        start: int = 0,
    ) -> Admitted: ...
    def decide(
        self,
        states: _ArrayLike,
        actions: _ArrayLike,
        rewards: Optional[_ArrayLike] = None,
        contexts: Optional[_ArrayLike] = None,
    ) -> Decision: ...
    @property
    def stats(self) -> FilterStats: ...
    @property
    def segment_len(self) -> int: ...
    @property
    def requery(self) -> _RequeryName: ...
    @property
    def noise_gate(self) -> Optional[float]: ...
    def set_noise_gate(self, gate: float) -> None: ...
    @property
    def memory(self) -> CosineMemory: ...
    def save(self, path: _Path) -> None: ...
    def load(self, path: _Path) -> None: ...
    def __len__(self) -> int: ...

def expert_segments(expert: _ArrayLike, segment_len: int) -> List[Tuple[int, int]]: ...

@final
class LabelNoise:
    """Label noise estimated from pairs of stored steps."""

    @property
    def var(self) -> float: ...
    @property
    def pairs(self) -> int: ...

def estimate_label_noise(memory: Union[CosineMemory, Sequence[Segment]], radius: float) -> Optional[LabelNoise]: ...

@final
class ResidualTally:
    """Residuals of the noise-aware consensus rule against their expected size, over decisions."""

    def __new__(cls) -> ResidualTally: ...
    def observe(self, item: Union[FilterOutput, Decision, Evidence]) -> None: ...
    @property
    def ratio(self) -> Optional[float]: ...
    @property
    def residual2(self) -> float: ...
    @property
    def expected(self) -> float: ...
    @property
    def steps(self) -> int: ...

_CalibrationEpisode = Union[Dict[str, Any], Tuple[_ArrayLike, _ArrayLike], Tuple[_ArrayLike, _ArrayLike, _ArrayLike]]

@final
class Calibration:
    """The report of :func:`calibrate` (errors in actions scaled to [-1, 1] by the bounds)."""

    @property
    def table(self) -> List[Dict[str, Any]]: ...
    @property
    def chosen(self) -> int: ...
    @property
    def within_limit(self) -> bool: ...
    @property
    def rule(self) -> ConsensusRule: ...
    @property
    def raw_error(self) -> float: ...
    @property
    def ceiling(self) -> float: ...
    @property
    def labels(self) -> int: ...
    @property
    def corrupted(self) -> int: ...
    @property
    def demo_var(self) -> Optional[float]: ...
    def to_dict(self) -> Dict[str, Any]: ...

def calibrate(
    episodes: List[_CalibrationEpisode],
    action_low: Sequence[float],
    action_high: Sequence[float],
    *,
    noise: Literal["gaussian", "gross"] = "gaussian",
    sigma: Optional[float] = None,
    fraction: Optional[float] = None,
    seed: int = 1000,
    segment_len: int = 8,
    memory_share: float = 0.5,
    max_clean_altered: float = 0.01,
    encoder: Optional[SegmentEncoder] = None,
    base: Optional[AdmissionRule] = None,
    grid: Optional[Dict[str, Sequence[float]]] = None,
    source: Literal["labels", "demos"] = "labels",
    noisy_memory: bool = False,
) -> Calibration: ...

# Pickling support (the targets of __reduce__).
def _rule_from_json(text: str) -> AdmissionRule: ...
def _encoder_from_json(text: str) -> SegmentEncoder: ...
def _filter_from_json(text: str) -> ConsistencyFilter: ...
