"""Fixtures made in worker processes: the same runs and files as one after the other, made
in one process per core (CI has two).

Workers are children of a ``forkserver``, as ``tdofdi detect --jobs`` uses (Pinocchio's
OpenMP is not safe in a plain fork of a process that used it). A job is a module-level
function and its arguments, so that it can be sent to a worker; what it returns comes back
in the order of the jobs.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

_POOL: list[Any] = []  # the session's pool, started on first use (its workers keep models)


def in_workers(fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]]) -> list[Any]:
    """``[fn(*job) for job in jobs]``, in one worker process per core (none for one job or
    one core). The workers live for the session: each imports tdofdi and loads a model
    once, not once per fixture."""
    cores = len(os.sched_getaffinity(0))
    if min(len(jobs), cores) <= 1:
        return [fn(*job) for job in jobs]
    if not _POOL:
        import atexit
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        context = multiprocessing.get_context("forkserver")
        _POOL.append(ProcessPoolExecutor(cores, mp_context=context))
        atexit.register(_POOL[0].shutdown)
    return list(_POOL[0].map(_apply, [fn] * len(jobs), jobs))


def _apply(fn: Callable[..., Any], job: tuple[Any, ...]) -> Any:
    return fn(*job)  # jobs of any length (map(fn, *zip(*jobs)) would cut them to the shortest)


def tdofdi(*args: str) -> tuple[int, str]:
    """``tdofdi ARGS`` through click's CliRunner, as the tests run it: (exit code, stderr)."""
    from .helpers import run

    result = run(*args)
    return result.exit_code, result.stderr
