"""Detection over many logs on several processes, reports in input order.

``tdofdi detect --jobs N`` hands each log to one of N worker processes. A worker loads the
nominal model once, reads its log, runs the observer and detection, writes the log's own
outputs (``--residuals-out``, ``--plot``) and sends back only the report, so no log-sized
array crosses a process boundary. Reports come back in the order of the inputs, as soon as
each is ready (the command's progress bar advances with them).

Workers are forked from a ``forkserver`` that has imported tdofdi, numpy and Pinocchio once
but never run anything: Pinocchio's parallel algorithms use OpenMP, which is not safe in a
child forked from a parent that used it (a plain fork of the command), and ``spawn`` would
import everything again in every worker. Each worker gets an equal share of the cores for the
model's own threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tdofdi_cli.model import NominalModel
    from tdofdi_cli.settings import Settings
    from tdofdi_cli.thresholds import Thresholds

# After detection, in the process that handled the log: (path, residuals, thresholds, report).
Outputs = Callable[..., None]

_worker: dict[str, Any] = {}


def cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0))


def detect_reports(
    paths: list[str],
    settings: Settings,
    th: Thresholds,
    jobs: int = 1,
    outputs: Outputs | None = None,
    model: NominalModel | None = None,
) -> Iterator[dict[str, Any]]:
    """Each log's detection report (:func:`tdofdi_cli.pipeline.detect_log`), in input order.

    ``jobs`` > 1 runs the logs in that many processes (never more than there are logs);
    ``outputs`` (picklable: a module-level function or a partial of one) writes a log's
    optional files where the log was processed. ``model``: the settings' model, when the
    caller has it already (used by the in-process path).
    """
    jobs = max(1, min(jobs, len(paths)))
    if jobs == 1:
        model = model or settings.load_model()
        for path in paths:
            yield _detect(path, settings, model, th, outputs)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    threads = max(1, cores() // jobs)
    ctx = multiprocessing.get_context("forkserver")
    # The server imports the heavy modules once; each worker is a fork of it.
    ctx.set_forkserver_preload(["tdofdi_cli.pipeline", "tdofdi_cli.detect", "pinocchio"])
    with ProcessPoolExecutor(
        jobs, mp_context=ctx, initializer=_init, initargs=(settings, th, outputs, threads)
    ) as ex:
        yield from ex.map(_detect_one, paths)


def _detect(
    path: str, settings: Settings, model: NominalModel, th: Thresholds, outputs: Outputs | None
) -> dict[str, Any]:
    from tdofdi_cli.pipeline import detect_log

    report, _, res = detect_log(path, settings, model, th)
    if res is not None and outputs is not None:
        outputs(path, res, th, report)
    return report


def _init(settings: Settings, th: Thresholds, outputs: Outputs | None, threads: int) -> None:
    model = settings.load_model()
    model.threads = threads  # the worker's share of the cores
    _worker.update(settings=settings, th=th, outputs=outputs, model=model)


def _detect_one(path: str) -> dict[str, Any]:
    return _detect(path, **_worker)
