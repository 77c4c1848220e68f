"""Deciding runs with the GIL released: another Python thread runs while a long decision is in
progress. With a 10 s switch interval the interpreter never takes the GIL from a thread that holds
it, so the main thread can only wake before the decision ends if the binding released it."""

import sys
import threading
import time

import numpy as np

import consistency_il as cil


def test_another_thread_runs_during_a_decision():
    rng = np.random.default_rng(0)
    steps, c = 600, 9
    memory = cil.CosineMemory(3)
    for _ in range(32):
        memory.insert(rng.normal(size=(steps, 2)), rng.normal(size=(steps, 1)), [1.0, 0.0, 0.0],
                      contexts=rng.normal(size=(steps, c)))
    rule = cil.ConsensusRule(radius=100.0, k_steps=16)
    args = (memory, rng.normal(size=(steps, 2)), rng.normal(size=(steps, 1)), [1.0, 0.0, 0.0])
    kwargs = {"contexts": rng.normal(size=(steps, c))}
    t = time.perf_counter()
    rule.decide(*args, **kwargs)
    assert time.perf_counter() - t > 0.01, "the decision must be long enough to observe"

    started, seen = threading.Event(), {}
    done = [False]

    def decide():
        started.set()
        rule.decide(*args, **kwargs)
        done[0] = True

    old = sys.getswitchinterval()
    sys.setswitchinterval(10.0)
    try:
        worker = threading.Thread(target=decide)
        worker.start()
        started.wait()  # returns only once the worker lets go of the GIL
        seen["done"] = done[0]
        worker.join()
    finally:
        sys.setswitchinterval(old)
    assert seen["done"] is False
