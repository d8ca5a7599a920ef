"""Many logs at once, results in input order: worker processes (``--jobs``) or a Dask cluster
(``--scheduler``, :mod:`tdofdi_cli.cluster`).

``tdofdi detect --jobs N`` hands each log to one of N worker processes. A worker builds the
command's :class:`~tdofdi_cli.pipeline.Analysis` once (the nominal model loaded once), reads
its log, runs the observer and detection, writes the log's own outputs (``--residuals-out``,
``--plot``) and sends back only the report, so no log-sized array crosses a process
boundary. Reports come back in the order of the inputs, as soon as each is ready (the
command's progress bar advances with them). A worker holds one log at a time: one that dies
(a signal) costs that log only, reported as an error naming the signal, and another worker
takes its place.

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
    if jobs > 1:
        jobs = affordable_jobs(jobs)
    if jobs == 1:
        for path in paths:
            yield _detect(analysis, path, outputs)
        return
    yield from _in_processes(analysis, paths, jobs, outputs)


# File descriptors the command keeps open for its pool (the forkserver's sockets, the
# resource tracker, the logs and outputs being read and written), and those of each worker
# (its pipe, its sentinel, the forkserver's connection), with room to spare.
POOL_FDS = 8
WORKER_FDS = 4


def affordable_jobs(jobs: int) -> int:
    """``jobs``, or as many workers as the file descriptors left under the soft limit
    (``ulimit -n``) allow, with a warning saying so: 1 (the logs run in this process) when
    not even two fit. Out of file descriptors half-way, the pool would fail in the
    forkserver, where no error can name the cause."""
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY:
        return jobs
    try:
        in_use = len(os.listdir("/proc/self/fd"))
    except OSError:
        return jobs  # no /proc: nothing to go by
    fit = max(1, (soft - in_use - POOL_FDS) // WORKER_FDS)
    if fit >= jobs:
        return jobs
    fit = fit if fit >= 2 else 1
    log.warning(
        "--jobs %d: %d file descriptors free of the %d allowed (ulimit -n): %s",
        jobs,
        max(0, soft - in_use),
        soft,
        f"{fit} workers" if fit > 1 else "the logs run in this process",
    )
    return fit


def _stream(path: str) -> bool:
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.logs.source import is_stream

    try:
        return is_stream(path)
    except TdofdiError:  # a device: its error is the log's report
        return False


def _detect(analysis: Analysis, path: str, outputs: Outputs | None) -> dict[str, Any]:
    """One log's report; a failure to write its outputs is this log's error, not the batch's."""
    from tdofdi_cli.pipeline import failure

    result = analysis.detect(path)
    if result.ok and outputs is not None and analysis.thresholds is not None:
        try:
            outputs(result, analysis.thresholds)
        except Exception as err:
            result.report.update(status="error", error=failure(err))
    return result.report


class _Worker:
    """One worker process and the parent's end of its pipe; ``holding``: the index of the
    log it is processing, if any."""

    def __init__(self, ctx: Any, initargs: tuple[Any, ...]) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(child, *initargs))
        self.process.start()
        child.close()  # the worker's end lives in the worker: its death closes the pipe
        self.holding: int | None = None

    def give(self, i: int, paths: list[str]) -> None:
        """Hand the worker log ``i``. A worker that died meanwhile holds it all the same:
        its death is that log's error (a worker that cannot take a log costs that one)."""
        self.holding = i
        try:
            self.conn.send(paths[i])
        except OSError:  # the worker is gone: its sentinel tells how
            pass

    def stop(self) -> None:
        """Ask the worker to finish, and wait for it (killed if it does not within
        :data:`STOP_SECONDS`): no process of it is left once this returns. A worker still
        holding a log (the command interrupted) is terminated at once."""
        if self.holding is not None:
            self.process.terminate()
        try:
            self.conn.send(None)
        except OSError:  # already dead
            pass
        self.process.join(STOP_SECONDS)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()
        self.process.close()


# How long a worker asked to stop may take to finish before it is killed, s.
STOP_SECONDS = 10.0


def _in_processes(
    analysis: Analysis, paths: list[str], jobs: int, outputs: Outputs | None
) -> Iterator[dict[str, Any]]:
    """The reports of ``paths`` from ``jobs`` worker processes, in input order.

    Each worker holds one log at a time, so a worker that dies (killed by a signal: the
    kernel's out-of-memory killer, a SIGBUS of a file mapping, a user's kill) costs that
    log only: its report is an error naming the signal, a fresh worker takes its place,
    and the other logs are processed as before. Every worker is joined, and the forkserver
    and resource tracker this started are stopped, before this returns (or is closed)."""
    import multiprocessing
    from multiprocessing.connection import wait

    threads = max(1, cores() // jobs)
    ctx = multiprocessing.get_context("forkserver")
    # The server imports the heavy modules once; each worker is a fork of it.
    ctx.set_forkserver_preload(["tdofdi_cli.pipeline", "tdofdi_cli.detect", "pinocchio"])
    initargs = (analysis.settings, analysis.thresholds, outputs, threads)
    helpers = _helpers()
    waiting = list(range(len(paths)))[::-1]  # popped from the end: input order
    ready: dict[int, dict[str, Any]] = {}
    workers: list[_Worker] = []
    following = 0  # the next report to yield
    try:
        while following < len(paths):
            while waiting and len(workers) < jobs:
                workers.append(_Worker(ctx, initargs))
            for w in workers:
                if w.holding is None and waiting:
                    w.give(waiting.pop(), paths)
            busy = [w for w in workers if w.holding is not None]
            wait([w.conn for w in busy] + [w.process.sentinel for w in busy])
            for w in busy:
                assert w.holding is not None
                i = w.holding
                report = _receive(w)
                if report is None and not w.process.is_alive():
                    report = _died(paths[i], w.process.exitcode)
                    w.holding = None
                    w.stop()
                    workers.remove(w)
                if report is not None:
                    ready[i] = report
                    w.holding = None
            while following in ready:
                yield ready.pop(following)
                following += 1
    finally:
        for w in workers:
            w.stop()
        _stop_helpers(helpers)


def _receive(w: _Worker) -> dict[str, Any] | None:
    """The report the worker sent, if it has sent one (None when it has not, or died)."""
    try:
        if w.conn.poll():
            report: dict[str, Any] = w.conn.recv()
            return report
    except (EOFError, OSError):  # the pipe closed: the worker died
        w.process.join()
    return None


def _died(path: str, exitcode: int | None) -> dict[str, Any]:
    """The error report of a log whose worker process died while processing it."""
    import signal

    from tdofdi_cli.detect import error_report

    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        how = f"killed by {name} ({signal.strsignal(-exitcode)})"
        if -exitcode == signal.SIGKILL:
            how += "; out of memory?"
    else:
        how = f"exited with status {exitcode}"
    return error_report(path, f"the worker process processing it was {how}")


def _helpers() -> list[Any]:
    """This process's forkserver and resource tracker (the tracker is the forkserver's
    companion, started with it) that are not running yet: those a pool started now is the
    first user of, which :func:`_stop_helpers` stops after it."""
    from multiprocessing import forkserver, resource_tracker

    servers = [
        (getattr(forkserver, "_forkserver", None), "_forkserver_pid"),
        (getattr(resource_tracker, "_resource_tracker", None), "_pid"),
    ]
    return [h for h, pid in servers if h is not None and getattr(h, pid, 0) is None]


def _stop_helpers(helpers: list[Any]) -> None:
    """Stop and reap ``helpers`` (:func:`_helpers`; their workers joined already), so that
    no process of the command outlives it: left to end with the command, they would be
    running, then defunct, after it exits. ``_stop`` is how Python's own tests stop them
    (there is no public way); the next pool starts them again. Helpers running before
    were started for another user of this process and are left to it."""
    for h in helpers:
        stop = getattr(h, "_stop", None)
        if stop is not None:
            try:
                stop()
            except OSError:  # gone already
                pass


def _serve(conn: Any, *initargs: Any) -> None:
    """A worker: the command's analysis built once, then each path it is sent answered with
    that log's report, until it is sent None."""
    from tdofdi_cli.detect import error_report
    from tdofdi_cli.pipeline import failure

    try:
        _init(*initargs)
        failed = None
    except Exception as err:  # every log it is given is then this error's
        failed = failure(err)
    try:
        while (path := conn.recv()) is not None:
            if failed is not None:
                conn.send(error_report(path, failed))
                continue
            try:
                report = _detect_one(path)
            except Exception as err:
                report = error_report(path, failure(err))
            conn.send(report)
    except (EOFError, KeyboardInterrupt):  # the command is gone, or interrupted
        pass
    finally:
        conn.close()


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
