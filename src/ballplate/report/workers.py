"""The processes beside ``reproduce``: worker pools that leave a Ctrl-C to it, a step run detached in a
worker from the start and merged back at its place, and the stopping of what was begun when the run
is interrupted."""

from __future__ import annotations

import contextlib
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields

from .context import Context


def ignore_interrupt() -> None:
    """A worker's initializer: a Ctrl-C at the terminal is for ``reproduce``, which stops the worker
    (a worker that died of it mid-step broke the pool's pipes, and the run ended without a word)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def workers(n: int):
    """A pool of ``n`` worker processes, fresh interpreters (a forked child would inherit this process's
    OpenGL and thread state) that leave a Ctrl-C to this one (:func:`ignore_interrupt`); interrupted,
    they are stopped rather than waited for (the executor has no public way to kill them)."""
    import signal
    import threading
    # the CLI lets SIGPIPE kill the process (for `| head`); a pool whose worker was stopped writes into
    # that worker's pipe while it shuts down, so here a broken pipe is an error the pool handles
    pipe = hasattr(signal, "SIGPIPE") and threading.current_thread() is threading.main_thread()
    before = signal.signal(signal.SIGPIPE, signal.SIG_IGN) if pipe else None
    pool = ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                               initializer=ignore_interrupt)
    try:
        yield pool
    except (KeyboardInterrupt, SystemExit):   # another error lets the running jobs finish, as before
        for worker in list((getattr(pool, "_processes", None) or {}).values()):
            worker.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        if pipe:
            signal.signal(signal.SIGPIPE, before)


#: the context's fields a step sets (the rest are the settings and the run's own)
RESULT_FIELDS = tuple(f.name for f in fields(Context)
                      if f.name not in ("out", "params", "quick", "controller", "video_quality", "tick", "started",
                                        "failures", "elapsed"))


def run_detached(step, settings: dict) -> dict:
    """Worker: ``step`` (a step function of ``report.steps``) on a context of ``settings``; returns what it
    set (:func:`merge_into`), and under ``"error"`` what it raised, if it did (what it had set before
    is kept, as when a step runs in the main process)."""
    import traceback
    ctx = Context(**settings)
    error = None
    try:
        step(ctx)
    except Exception as exc:
        error = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return {**{f: getattr(ctx, f) for f in RESULT_FIELDS}, "error": error}


def merge_into(ctx: Context, found: dict) -> None:
    """A detached step's results into ``ctx``: its figures, captions and side runs added, its fields set."""
    found = dict(found)
    error = found.pop("error", None)
    for f, v in found.items():
        if v is None or (isinstance(v, (dict, list)) and not v):   # a field this step did not set
            continue
        cur = getattr(ctx, f)
        if isinstance(cur, dict) and isinstance(v, dict):
            cur.update(v)
        elif isinstance(cur, list) and isinstance(v, list):
            cur.extend(v)
        else:
            setattr(ctx, f, v)
    if error is not None:
        raise RuntimeError(error)   # recorded as this step's failure, its results kept


def stop_started(ctx: Context) -> None:
    """Stop what :func:`start_hmi` began and no step collected (the run was interrupted): the process
    and its session (the HMI server and the browser it started)."""
    import os
    import signal
    for proc in ctx.started.values():
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait()
    ctx.started.clear()
