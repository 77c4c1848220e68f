"""Gymnasium-shaped input (issue 31): (T,) actions for a 1-D action space, T + 1 observations
(the one after the last step is dropped), and errors that name the argument and the expected shape."""

import numpy as np
import pytest

import consistency_il as cil


def make():
    f = cil.ConsistencyFilter(cil.ContextEncoder(3, 1.7), cil.ConsensusRule(), segment_len=4)
    states = np.stack([np.linspace(-1, 1, 12), np.ones(12), np.zeros(12)], axis=1)
    f.seed_demo(states, np.full((12, 1), 0.5))
    return f, states


def test_one_d_actions_and_t_plus_one_observations_read_as_the_two_d_form():
    f, states = make()
    g, _ = make()
    actions = np.full(12, 0.5)
    actions[6] = 2.0
    expert = np.arange(12) >= 4
    observations = np.vstack([states, states[-1:] + 0.1])  # T + 1 rows, as a rollout records them
    a = f.filter_episode(observations, actions, expert)
    b = g.filter_episode(states, actions.reshape(-1, 1), expert)
    assert np.array_equal(a.indices, b.indices) and len(a) > 0
    assert np.array_equal(a.actions, b.actions)
    assert np.array_equal(a.changed, b.changed) and a.changed.any()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"rewards": np.zeros(10)}, r"rewards has 10 values, expected 12 \(one per step"),
        ({"contexts": np.zeros((9, 3))}, r"contexts has 9 rows, expected 12 \(one per step"),
    ],
)
def test_a_wrong_length_names_the_argument_that_has_it(kwargs, message):
    f, states = make()
    size = len(f)
    with pytest.raises(cil.ConsistencyError, match=message):
        f.filter_episode(states, np.full((12, 1), 0.5), np.ones(12, bool), **kwargs)
    assert len(f) == size


def test_actions_of_three_dimensions_are_refused_with_the_shapes_accepted():
    f, states = make()
    with pytest.raises(cil.ConsistencyError, match=r"actions must be a 2-D array \(steps, dim\) or"):
        f.filter_episode(states, np.zeros((12, 1, 1)), np.ones(12, bool))


def test_a_negative_episode_id_is_a_value_error_and_a_missing_file_names_its_path(tmp_path):
    f, states = make()
    with pytest.raises(cil.ConsistencyError, match="episode must be a non-negative integer, got -1"):
        f.filter_episode(states, np.full((12, 1), 0.5), np.ones(12, bool), episode=-1)
    with pytest.raises(cil.ConsistencyError, match="episode must be a non-negative integer, got -3"):
        f.seed_demo(states, np.full((12, 1), 0.5), episode=-3)
    missing = tmp_path / "nope.json"
    with pytest.raises(FileNotFoundError, match="nope.json"):
        f.load(str(missing))
    with pytest.raises(FileNotFoundError, match="nope.json"):
        cil.CosineMemory.load(missing)
