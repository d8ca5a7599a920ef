"""``tdofdi detect``: faults and alarms in logs, against calibrated thresholds."""

from __future__ import annotations

import sys

import click

from tdofdi_cli.cli.common import progress
from tdofdi_cli.cli.options import all_observer_options, pop_settings


@click.command("detect")
@click.argument("logs", nargs=-1, type=str, required=True)
@click.option(
    "--thresholds",
    "thresholds_path",
    default=None,
    metavar="FILE",
    help="Thresholds from tdofdi calibrate (default: the settings file's, else thresholds.json).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json", "jsonl", "csv"]),
    default=None,
    help="Report format. Default: table on a terminal, jsonl otherwise.",
)
@all_observer_options
def command(logs, thresholds_path, fmt, **kwargs) -> None:
    """Detect and isolate faults in LOGS.

    For each log: whether a sensor or an actuator fault happened, on which joint, when, and
    how large; consequential alarms on other joints; the status of every joint; what was
    found wrong with the log. An unreadable log is reported with status "error" and does not
    stop the others.

    Exit status: 0 every log healthy, 1 a fault in at least one log, 2 an error (bad usage, an
    unreadable log, thresholds that do not match).
    """
    from tdofdi_cli.errors import ExitStatus
    from tdofdi_cli.pipeline import detect_log
    from tdofdi_cli.report import render
    from tdofdi_cli.thresholds import load_thresholds

    settings = pop_settings(kwargs)
    th = load_thresholds(thresholds_path or settings.thresholds or "thresholds.json")
    model = settings.load_model()
    fmt = fmt or ("table" if sys.stdout.isatty() else "jsonl")
    reports = []
    with progress(list(logs), "detecting") as items:
        for path in items:
            report, _, _ = detect_log(path, settings, model, th)
            reports.append(report)
    click.echo(render(reports, fmt), nl=False)
    if any(r["status"] == "error" for r in reports):
        for r in reports:
            if r["status"] == "error":
                click.echo(f"tdofdi: error: {r['log']}: {r['error']}", err=True)
        sys.exit(ExitStatus.ERROR)
    sys.exit(ExitStatus.FAULT if any(r["status"] == "fault" for r in reports) else ExitStatus.OK)
