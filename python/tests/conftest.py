"""Shared helpers of the binding's tests."""

import json
import os
import pathlib

import numpy as np
import pytest

import consistency_il as cil

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parent.parent


def f32(x):
    """A fixture number (or nested list) as float32, the binding's element type."""
    return np.asarray(x, dtype=np.float32)


@pytest.fixture(scope="session")
def fixture():
    with open(HERE / "fixtures" / "decisions.json") as f:
        return json.load(f)


# The flat consensus keys each test mode does not read: the binding refuses them (no setting is
# accepted and ignored), so the fixture's full flat configs are passed without them.
IGNORED = {
    "noise-aware": {"z", "tau_a", "chunk_frac", "chunk_support"},
    "fixed": {"z", "tau_floor", "noise_min_weight", "noise_demo_var", "noise_gate"},
    "noise-scaled": {"tau_a", "noise_min_weight", "noise_demo_var", "noise_gate"},
}


def consensus_mode(config):
    if config.get("noise_kappa", 0.0) > 0:
        return "noise-aware"
    return "fixed" if config.get("tau_a") is not None else "noise-scaled"


def consensus_active(config):
    """The keys of a flat consensus config that its test mode reads."""
    return {k: v for k, v in config.items() if k not in IGNORED[consensus_mode(config)]}


def make_rule(spec):
    family, config = spec["family"], spec["config"]
    if family == "consensus":
        config = consensus_active(config)
    if family == "consistency":
        return cil.ConsistencyRule(**config)
    if family == "consensus":
        return cil.ConsensusRule(**config)
    if family == "similarity":
        return cil.SimilarityGate(config["tau_sim"])
    if family == "admit_all":
        return cil.AdmitAll()
    raise AssertionError(f"unknown rule family {family}")


def make_encoder(spec):
    if spec["kind"] == "context":
        return cil.ContextEncoder(spec["context_dim"], spec["length_scale"])
    return cil.MeanPoolEncoder(
        spec["state_dim"], spec["action_dim"], action_weight=spec["action_weight"], bias=spec["bias"]
    )


@pytest.fixture(scope="session")
def cli_binary():
    """The `consistency-il` binary (built by `cargo build --release`), or skip."""
    path = os.environ.get("CONSISTENCY_IL_BIN") or str(REPO / "target" / "release" / "consistency-il")
    if not os.path.exists(path):
        message = f"no consistency-il binary at {path} (build it with cargo build --release, or set CONSISTENCY_IL_BIN)"
        if os.environ.get("CIL_REQUIRE_BIN"):
            pytest.fail(message)
        pytest.skip(message)
    return path
