"""The processes beside ``reproduce`` (``report.workers``): a detached step's results come back whole,
also when it fails midway, and a Ctrl-C stops the workers instead of waiting for them."""

import time

import pytest

from ballplate.report.context import Context
from ballplate.report.workers import merge_into, run_detached, workers


def half_done(ctx):
    """A step that sets one result and then fails (a module-level function: workers import it)."""
    ctx.agreement = {"done": 1}
    ctx.figures["agreement"] = ["a.png"]
    raise ValueError("the second half failed")


def sleeper(seconds):
    time.sleep(seconds)
    return seconds


def test_a_detached_step_that_fails_keeps_what_it_set():
    with workers(1) as pool:
        found = pool.submit(run_detached, half_done, {"quick": True}).result()
    ctx = Context()
    ctx.figures["tests"] = ["t.png"]
    with pytest.raises(RuntimeError, match="ValueError: the second half failed"):
        merge_into(ctx, found)
    assert ctx.agreement == {"done": 1} and ctx.figures == {"tests": ["t.png"], "agreement": ["a.png"]}


def test_an_interrupt_stops_the_workers_and_another_error_waits_for_them():
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with workers(1) as pool:
            fut = pool.submit(sleeper, 60.0)
            time.sleep(3.0)            # the worker has started and is sleeping
            raise KeyboardInterrupt
    assert time.perf_counter() - t0 < 30   # stopped: a pool that waited would take the sleep's 60 s
    t0 = time.perf_counter()
    with pytest.raises(ValueError):
        with workers(1) as pool:
            fut = pool.submit(sleeper, 2.0)
            time.sleep(0.5)
            raise ValueError("not an interrupt")
    assert fut.result() == 2.0 and time.perf_counter() - t0 >= 2.0   # the running job was let finish
