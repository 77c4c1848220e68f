"""consistency_il.client drives the `consistency-il filter` service and decides as the binding does."""

import numpy as np
import pytest

import consistency_il as cil
from consistency_il.client import FilterClient, ServiceError, ServiceTimeout


def episode():
    states = np.stack([np.arange(24) * 0.1, np.ones(24)], axis=1)
    actions = np.full((14, 1), 0.5)
    actions[4:12, 0] = [0.0, 1.0] * 4
    actions[13, 0] = 0.9
    expert = np.array([False] * 4 + [True] * 8 + [False, True])
    return states, actions, expert


def test_the_client_matches_the_binding(cli_binary, tmp_path):
    states, actions, expert = episode()
    settings = {"admission": "consensus", "segment_len": 4, "consensus.min_support": 3}
    with FilterClient(cli_binary, encoder="context", settings=settings) as client:
        assert client.stats()["version"] == 2
        assert client.seed_demo(states, np.full((24, 1), 0.5))["stored"] == 6
        got = client.filter_episode(states[:14], actions, expert)
        client.save(tmp_path / "m.json")
    f = cil.ConsistencyFilter(cil.ContextEncoder(2, np.sqrt(2.0)), cil.ConsensusRule(min_support=3), segment_len=4)
    f.seed_demo(states, np.full((24, 1), 0.5))
    want = f.filter_episode(states[:14], actions, expert, episode=1)
    assert got["indices"] == want.indices.tolist()
    assert np.array_equal(np.asarray(got["actions"], np.float32), want.actions)
    assert [b["outcome"] for b in got["blocks"]] == [b.outcome for b in want.blocks]
    assert got["stats"] == want.stats.to_dict()
    # The service's snapshot loads in Python as the same memory.
    assert cil.CosineMemory.load(tmp_path / "m.json") == f.memory
    # A Python filter's snapshot (with its settings) loads in the service, as the same memory.
    f.save(tmp_path / "f.json")
    with FilterClient(cli_binary, encoder="context", settings=settings) as client:
        assert client.load(tmp_path / "f.json")["op"] == "load"
        assert client.stats()["memory_size"] == len(f)
        client.save(tmp_path / "back.json")
    assert cil.CosineMemory.load(tmp_path / "back.json") == f.memory


def test_errors_raise_and_the_service_goes_on(cli_binary):
    with FilterClient(cli_binary) as client:
        with pytest.raises(ServiceError, match="no built-in encoder"):
            client.insert([[0.0, 1.0]], [[1.0]])
        with pytest.raises(ServiceError, match="zero norm") as e:
            client.insert([[0.0, 1.0]], [[1.0]], embedding=[0.0, 0.0])
        assert e.value.line == 2
        assert client.insert([[0.0, 1.0]], [[1.0]], embedding=[1.0, 0.0])["stored_as"] == 0
        d = client.decide([[0.0, 1.0]], [[1.0]], embedding=[1.0, 0.0])
        # The default rule (consensus) needs 5 supporting steps; one stored step supports none.
        assert (d["decision"], d["reason"]) == ("keep", "unsupported")
        assert client.stats()["memory_size"] == 1


@pytest.mark.parametrize(
    "settings",
    [
        {"admission": "consensus", "segment_len": 4, "consensus": {"min_support": 3, "radius": 1.0}, "requery": "drop"},
        {"admission": "consistency", "segment_len": 4, "rule": {"tau_sim": 0.5, "tau_a": 0.2}, "encoder": "mean-pool"},
        {"admission": "similarity", "segment_len": 4, "capacity": 5},
    ],
)
def test_the_same_settings_give_the_same_filter(cli_binary, settings):
    """filter_from_settings builds the filter the service builds from the same settings."""
    states, actions, expert = episode()
    pairs = {}
    for key, value in settings.items():
        if isinstance(value, dict):
            pairs.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            pairs[key] = value
    encoder = settings.get("encoder", "context")
    with FilterClient(cli_binary, encoder=encoder, settings=pairs) as client:
        client.seed_demo(states, np.full((24, 1), 0.5))
        got = client.filter_episode(states[:14], actions, expert)
    f = cil.filter_from_settings(settings, state_dim=2, action_dim=1)
    f.seed_demo(states, np.full((24, 1), 0.5))
    want = f.filter_episode(states[:14], actions, expert, episode=1)
    assert got["indices"] == want.indices.tolist()
    assert np.array_equal(np.asarray(got["actions"], np.float32).reshape(-1, 1), want.actions)
    assert [b["outcome"] for b in got["blocks"]] == [b.outcome for b in want.blocks]
    assert [b["decision"] and b["decision"]["decision"] for b in got["blocks"]] == [
        b.decision and b.decision.kind for b in want.blocks
    ]
    assert got["stats"] == want.stats.to_dict()


def test_unknown_settings_are_refused():
    with pytest.raises(TypeError, match="unknown settings"):
        cil.filter_from_settings({"admision": "consensus"}, 2, 1)
    with pytest.raises(cil.ConsistencyError, match="encoder must be"):
        cil.filter_from_settings({"encoder": "none"}, 2, 1)


# Issue 32, defect 9: a timeout per request, the service's stderr when it dies, the real error for
# NaN/Inf, and the package's own error type after close().


def test_a_request_without_an_answer_times_out_and_closes_the_client(cli_binary):
    import os
    import signal
    import time

    client = FilterClient(cli_binary, timeout=1.0)
    assert client.stats()["memory_size"] == 0
    os.kill(client._proc.pid, signal.SIGSTOP)  # a hung service: reads nothing, answers nothing
    start = time.monotonic()
    with pytest.raises(ServiceTimeout, match="no answer from the filter service within 1.0 s"):
        client.stats()
    assert time.monotonic() - start < 10
    assert client._proc.poll() is not None  # stopped, not left behind
    with pytest.raises(ServiceError, match="closed"):
        client.stats()
    client.close()


def test_the_default_timeout_is_documented_and_settable(cli_binary):
    from consistency_il import client as module

    assert module.DEFAULT_TIMEOUT == 60.0
    with FilterClient(cli_binary) as client:
        assert client.timeout == 60.0
        client.timeout = None  # no limit
        assert client.stats()["version"] == 2


def test_a_service_that_dies_is_reported_with_its_stderr(cli_binary):
    # The service refuses an unknown setting at start: its message is on stderr.
    client = FilterClient(cli_binary, settings={"no_such_setting": 1})
    with pytest.raises(ServiceError, match=r"(?s)exited with status \d+: .*no_such_setting"):
        client.stats()
    with pytest.raises(ServiceError, match="closed"):
        client.stats()
    # A killed one says so too, instead of an empty message.
    import os
    import signal

    client = FilterClient(cli_binary)
    assert client.stats()["memory_size"] == 0
    os.kill(client._proc.pid, signal.SIGKILL)
    client._proc.wait()
    with pytest.raises(ServiceError, match="killed by signal 9"):
        client.stats()


def test_nan_and_inf_are_refused_with_the_real_error(cli_binary):
    with FilterClient(cli_binary) as client:
        for bad in (float("nan"), float("inf"), -np.inf):
            with pytest.raises(ServiceError, match=r"request\['embedding'\]\[1\] is not a finite number"):
                client.insert([[0.0, 1.0]], [[1.0]], embedding=np.array([1.0, bad]))
        with pytest.raises(ServiceError, match=r"request\['states'\]\[0\]\[0\] is not a finite number"):
            client.decide(np.array([[np.nan, 1.0]]), [[1.0]], embedding=[1.0, 0.0])
        # Nothing was sent: the stream is in step and the memory empty.
        assert client.insert([[0.0, 1.0]], [[1.0]], embedding=[1.0, 0.0])["stored_as"] == 0
        assert client.stats()["memory_size"] == 1
        # Too large for float32: the service's own error comes back, matched to its request.
        with pytest.raises(ServiceError, match="not finite|finite|1e39|out of range") as e:
            client.insert([[1e39, 1.0]], [[1.0]], embedding=[1.0, 0.0])
        assert "out of order" not in str(e.value)


def test_a_closed_client_raises_the_packages_own_error(cli_binary):
    client = FilterClient(cli_binary)
    client.close()
    client.close()  # harmless
    with pytest.raises(ServiceError, match="the client is closed") as e:
        client.stats()
    assert isinstance(e.value, cil.ConsistencyError) and isinstance(e.value, ValueError)
