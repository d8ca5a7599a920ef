"""``tdofdi detect``: faults and alarms in logs, against calibrated thresholds."""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import TYPE_CHECKING, Any

import click

from tdofdi_cli.cli.common import (
    output_file,
    progress,
    refuse_overwriting_inputs,
    thresholds_file,
    warn,
)
from tdofdi_cli.cli.options import (
    SettingsCommand,
    all_observer_options,
    cluster_options,
    history_options,
    pop_settings,
    report_format_option,
    verbosity_options,
)

if TYPE_CHECKING:
    from tdofdi_cli.pipeline import LogResult


def stem_of(path: str) -> str:
    """A log's name without folder and extensions (``stdin`` for -): ``{stem}``."""
    from pathlib import Path

    return "stdin" if path == "-" else Path(path).name.split(".")[0]


def per_log_path(template: str | None, paths: list[str], option: str) -> dict[str, str]:
    """The file each log's ``option`` output goes to: ``{stem}`` in ``template`` becomes the
    log's file name without its extension (``stdin`` for -). Without ``{stem}``, one log only."""
    from pathlib import Path

    from tdofdi_cli.errors import BadOptions

    if template is None:
        return {}
    if "{stem}" not in template and len(paths) > 1:
        raise BadOptions(
            f"{option} {template} with {len(paths)} logs: put {{stem}} in the file name "
            f"(e.g. {option} '{{stem}}{Path(template).suffix}') to write one file per log"
        )
    out: dict[str, str] = {}
    for p in paths:
        stem = stem_of(p)
        target = template.replace("{stem}", stem)
        full = str(Path(target).absolute())  # the same file wherever the log is processed
        if full in out.values():
            raise BadOptions(f"{option}: two logs named {stem} would both write {target}")
        folder = Path(target).parent
        if not folder.is_dir():
            raise BadOptions(f"{option} {target}: folder {folder} does not exist")
        out[p] = full
    return out


@click.command("detect", cls=SettingsCommand)
@click.argument("logs", nargs=-1, type=str, required=True)
@click.option(
    "--thresholds",
    "thresholds_path",
    default=None,
    metavar="FILE",
    help="Thresholds from tdofdi calibrate (default: the settings file's, else thresholds.json).",
)
@report_format_option
@click.option(
    "--residuals-out",
    default=None,
    metavar="FILE",
    help="Also write the residuals: MCAP (.mcap; residuals, thresholds and detected events as "
    "JSON channels for Foxglove or PlotJuggler) or CSV (any other name). With several logs, "
    "put {stem} in FILE; it becomes each log's name.",
)
@click.option(
    "--plot",
    "plot_path",
    default=None,
    metavar="FILE.png",
    help="Also write a PNG of each joint's residuals, bounds and fault onsets. With several "
    "logs, put {stem} in FILE.png.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Logs processed side by side, each in its own process (for a sweep over many logs: "
    "the number of cores). Reports keep the order of LOGS.",
)
@cluster_options
@history_options
@all_observer_options
@verbosity_options
def command(
    logs: tuple[str, ...],
    thresholds_path: str | None,
    fmt: str,
    residuals_out: str | None,
    plot_path: str | None,
    jobs: int,
    **kwargs: Any,
) -> None:
    """Detect and isolate faults in LOGS.

    For each log: whether a sensor or an actuator fault happened, on which joint, when, and
    how large; consequential alarms on other joints; the status of every joint; what was
    found wrong with the log. An unreadable log is reported with status "error" and does not
    stop the others. The report goes to stdout; --residuals-out and --plot files are
    overwritten. A log may be named by URL (s3://, gs://, https://, file://), read through
    fsspec (pip install 'tdofdi[dask]' and the store's own package).

    Exit status: 0 every log healthy, 1 a fault in at least one log, 2 an error (bad usage, an
    unreadable log, thresholds that do not match).
    """
    from tdofdi_cli.errors import BadOptions, ExitStatus
    from tdofdi_cli.parallel import detect_reports
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.thresholds import load_thresholds

    paths = list(logs)
    if "-" in paths and len(paths) > 1:
        raise BadOptions("stdin (-) can only be the only log")
    residual_files = per_log_path(residuals_out, paths, "--residuals-out")
    plot_files = per_log_path(plot_path, paths, "--plot")
    settings = pop_settings(kwargs)
    th_path = thresholds_file(thresholds_path, settings, "need")
    assert th_path is not None
    if not os.path.lexists(th_path):  # a FIFO, a dangling link: refused by what it is below
        raise BadOptions(
            f"no thresholds file {th_path}: run tdofdi calibrate on fault-free logs first, "
            "or give --thresholds FILE"
        )
    th = load_thresholds(th_path)
    refuse_overwriting_inputs(
        [("--residuals-out", f) for f in residual_files.values()]
        + [("--plot", f) for f in plot_files.values()]
        + [("--history", settings.history)],
        settings,
        paths,
        ("the thresholds file", th_path),
        thresholds=th,
    )
    analysis = Analysis(settings, thresholds=th)
    reports: list[dict[str, Any]] = []
    outputs = functools.partial(write_outputs, residual_files, plot_files)
    with contextlib.ExitStack() as stack:
        record = None
        if settings.history is not None:
            from tdofdi_cli import history

            db = stack.enter_context(history.connect(settings.history))
            digest = history.thresholds_digest(th)
            record = functools.partial(_record, db, digest, settings.cell)
        items = stack.enter_context(progress(paths, "detecting"))
        arriving = (r for _, r in zip(items, detect_reports(analysis, paths, jobs, outputs)))
        emit_reports(arriving, fmt, reports, record)
    if any(r["status"] == "error" for r in reports):
        for r in reports:
            if r["status"] == "error":
                where = "" if r["error"].startswith(r["log"]) else f"{r['log']}: "
                click.echo(f"tdofdi: error: {where}{r['error']}", err=True)
        sys.exit(ExitStatus.ERROR)
    sys.exit(ExitStatus.FAULT if any(r["status"] == "fault" for r in reports) else ExitStatus.OK)


def _record(db: Any, thresholds: str, cell: str, report: dict[str, Any]) -> None:
    """A log's entry in the history; a failure to write it is this log's error."""
    import sqlite3

    from tdofdi_cli.history import record

    try:
        record(db, report, thresholds, cell)
    except sqlite3.Error as err:
        report.update(status="error", error=f"history: {err}")


def emit_reports(
    reports: Iterable[dict[str, Any]],
    fmt: str,
    done: list[dict[str, Any]],
    record: Callable[[dict[str, Any]], None] | None = None,
) -> None:
    """Write each log's report to stdout as it arrives (flushed: a pipe reader, or an
    interrupted sweep, has every log done so far); ``done`` collects them for the exit code;
    ``record`` adds each to the history first (a report printed is a log kept). The one
    reporting path of detect, whatever computes the reports."""
    from tdofdi_cli.report import render_stream

    def collect() -> Iterator[dict[str, Any]]:
        for r in reports:
            if record is not None:
                record(r)
            done.append(r)
            for w in r["warnings"]:  # what was wrong with the log, on stderr too (-q: none)
                warn(f"{r['log']}: {w}")
            yield r

    pieces = render_stream(collect(), fmt)
    for piece in pieces:
        try:
            click.echo(piece, nl=False)
            sys.stdout.flush()
        except BrokenPipeError:
            # The reader closed stdout (``| head``): the logs left are still detected, with
            # nothing more written, so that the exit status is every log's verdict.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            for _ in pieces:
                pass
            return


def write_outputs(
    residual_files: dict[str, str], plot_files: dict[str, str], result: LogResult, th: Any
) -> None:
    """The --residuals-out and --plot files of one log (run where the log was processed)."""
    res, report, blocks = result.residuals, result.report, result.blocks
    if res is None and blocks is None:
        return
    if result.path in residual_files:
        target = residual_files[result.path]
        from tdofdi_cli.export import export_format, write_residuals_csv, write_residuals_mcap

        if export_format(target) == "mcap":
            with output_file(target, binary=True) as out:
                if res is not None:
                    write_residuals_mcap(res, out, th, report)
                else:  # a long log: its blocks again, one after the other
                    assert blocks is not None
                    pieces = ((b.residuals, b.stats) for b in blocks.blocks())
                    write_residuals_mcap(
                        pieces, out, th, report, blocks.model.joints, blocks.log.sample_time
                    )
        else:
            with output_file(target) as out:
                if res is not None:
                    write_residuals_csv(res, out)
                else:
                    assert blocks is not None
                    write_residuals_csv((b.residuals for b in blocks.blocks()), out)
    if result.path in plot_files:
        from tdofdi_cli.plot import save_residual_plot

        whole = result.whole_residuals()  # a figure of the whole log needs all of it
        assert whole is not None
        with output_file(plot_files[result.path], binary=True) as out:
            save_residual_plot(out, whole, th, report)
