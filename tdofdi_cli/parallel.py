"""Many logs at once, results in input order: worker processes (``--jobs``) or a Dask cluster
(``--scheduler``, :mod:`tdofdi_cli.cluster`).

``tdofdi detect --jobs N`` hands each log to one of N worker processes. A worker builds the
command's :class:`~tdofdi_cli.pipeline.Analysis` once (the nominal model loaded once), reads
its log, runs the observer and detection, writes the log's own outputs (``--residuals-out``,
``--plot``) and sends back only the report, so no log-sized array crosses a process
boundary. Reports come back in the order of the inputs, as soon as each is ready (the
command's progress bar advances with them).

Workers are forked from a ``forkserver`` that has imported tdofdi, numpy and Pinocchio once
but never run anything: Pinocchio's parallel algorithms use OpenMP, which is not safe in a
child forked from a parent that used it (a plain fork of the command), and ``spawn`` would
import everything again in every worker. Each worker gets an equal share of the cores for the
model's own threads.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tdofdi_cli.pipeline import Analysis, LogResult
    from tdofdi_cli.settings import Settings
    from tdofdi_cli.thresholds import CalibrationRun, Thresholds

# After detection, in the process that handled the log: (result, thresholds).
Outputs = Callable[["LogResult", "Thresholds"], None]

_worker: dict[str, Any] = {}
log = logging.getLogger(__name__)


def cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0))


def detect_reports(
    analysis: Analysis, paths: list[str], jobs: int = 1, outputs: Outputs | None = None
) -> Iterator[dict[str, Any]]:
    """Each log's detection report (:meth:`Analysis.detect`), in input order.

    ``jobs`` > 1 runs the logs in that many processes (never more than there are logs);
    ``outputs`` (picklable: a module-level function or a partial of one) writes a log's
    optional files where the log was processed. With a ``scheduler`` setting, each log is a
    task on that Dask cluster instead (:mod:`tdofdi_cli.cluster`) and ``jobs`` is not used.
    """
    if analysis.settings.scheduler:
        from tdofdi_cli.cluster import run_on_cluster
        from tdofdi_cli.detect import error_report

        args = (os.getcwd(), analysis.settings, analysis.thresholds, outputs)
        yield from run_on_cluster(
            analysis.settings.scheduler, paths, _detect_on_worker, args, error_report
        )
        return
    jobs = max(1, min(jobs, len(paths)))
    if jobs > 1 and any(_stream(p) for p in paths):
        log.info("stdin, pipes and FIFOs are read in this process: --jobs 1")
        jobs = 1  # a worker process cannot open this process's pipes
    if jobs == 1:
        for path in paths:
            yield _detect(analysis, path, outputs)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    threads = max(1, cores() // jobs)
    ctx = multiprocessing.get_context("forkserver")
    # The server imports the heavy modules once; each worker is a fork of it.
    ctx.set_forkserver_preload(["tdofdi_cli.pipeline", "tdofdi_cli.detect", "pinocchio"])
    with ProcessPoolExecutor(
        jobs,
        mp_context=ctx,
        initializer=_init,
        initargs=(analysis.settings, analysis.thresholds, outputs, threads),
    ) as ex:
        yield from ex.map(_detect_one, paths)


def _stream(path: str) -> bool:
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.logs.source import is_stream

    try:
        return is_stream(path)
    except TdofdiError:  # a device: its error is the log's report
        return False


def _detect(analysis: Analysis, path: str, outputs: Outputs | None) -> dict[str, Any]:
    """One log's report; a failure to write its outputs is this log's error, not the batch's."""
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.pipeline import internal_error

    result = analysis.detect(path)
    if result.ok and outputs is not None and analysis.thresholds is not None:
        try:
            outputs(result, analysis.thresholds)
        except Exception as err:
            message = str(err) if isinstance(err, TdofdiError) else internal_error(err)
            result.report.update(status="error", error=message)
    return result.report


def _init(settings: Settings, th: Thresholds | None, outputs: Outputs | None, threads: int) -> None:
    from tdofdi_cli.pipeline import Analysis

    analysis = Analysis(settings, thresholds=th)
    analysis.model.threads = threads  # the worker's share of the cores
    _worker.update(analysis=analysis, outputs=outputs)


def _detect_one(path: str) -> dict[str, Any]:
    return _detect(_worker["analysis"], path, _worker["outputs"])


def worker_path(path: str, cwd: str) -> str:
    """Where a worker finds the log the user named ``path`` in the folder ``cwd``: a URL as
    it is (:mod:`tdofdi_cli.logs.remote`), a relative path from the command's folder."""
    from tdofdi_cli.logs.remote import is_url

    return path if is_url(path) else os.path.join(cwd, path)


def _detect_on_worker(
    path: str, cwd: str, settings: Settings, th: Thresholds | None, outputs: Outputs | None
) -> dict[str, Any]:
    """One log's report on a Dask worker: the log read at ``path`` from the command's working
    folder ``cwd`` (a worker's own is another), reported under the name the user gave."""
    from tdofdi_cli.cluster import worker_analysis

    where = worker_path(path, cwd)
    result = worker_analysis(settings, th).detect(where)
    result.path = path
    result.report["log"] = path
    if "error" in result.report:
        result.report["error"] = result.report["error"].replace(where, path)
    if result.ok and outputs is not None and th is not None:
        outputs(result, th)
    return result.report


def calibration_runs(analysis: Analysis, paths: list[str]) -> Iterator[CalibrationRun]:
    """Each log's calibration run (:meth:`Analysis.calibration_run`), in input order: here,
    or as tasks on the Dask cluster of the ``scheduler`` setting. A log that cannot be read
    stops calibration with its error, as here."""
    address = analysis.settings.scheduler
    if not address:
        for path in paths:
            yield analysis.calibration_run(path)
        return
    from tdofdi_cli.cluster import run_on_cluster
    from tdofdi_cli.errors import BadLog

    def failed(path: str, message: str) -> CalibrationRun:
        raise BadLog(f"{path}: {message}")

    args = (os.getcwd(), analysis.settings)
    yield from run_on_cluster(address, paths, calibration_run_on_worker, args, failed)


def calibration_run_on_worker(path: str, cwd: str, settings: Settings) -> CalibrationRun:
    """One log's calibration run on a Dask worker (``path`` from the command's folder
    ``cwd``, named as the user gave it)."""
    from dataclasses import replace

    from tdofdi_cli.cluster import worker_analysis
    from tdofdi_cli.errors import TdofdiError

    where = worker_path(path, cwd)
    try:
        run = worker_analysis(settings, None).calibration_run(where)
    except TdofdiError as err:
        raise type(err)(str(err).replace(where, path)) from None
    return replace(run, path=path, log=replace(run.log, path=path))
