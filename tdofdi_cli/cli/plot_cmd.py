"""``tdofdi plot``: a PNG of a log's residuals, bounds and detected fault onsets."""

from __future__ import annotations

from typing import Any

import click

from tdofdi_cli.cli.common import (
    note,
    output_file,
    refuse_overwriting_inputs,
    thresholds_file,
    warn,
)
from tdofdi_cli.cli.options import (
    SettingsCommand,
    all_observer_options,
    pop_settings,
    verbosity_options,
)


@click.command("plot", cls=SettingsCommand)
@click.argument("log", type=str)
@click.option(
    "--thresholds",
    "thresholds_path",
    default=None,
    metavar="FILE",
    help="Thresholds from tdofdi calibrate: draw the bounds, detect, and mark the onsets "
    "(default: the settings file's thresholds when that file exists; else residuals only).",
)
@click.option(
    "-o",
    "--output",
    required=True,
    metavar="FILE.png",
    help="PNG file to write (overwritten).",
)
@all_observer_options
@verbosity_options
def command(log: str, thresholds_path: str | None, output: str, **kwargs: Any) -> None:
    """Plot the residuals of LOG, one row per joint, in the style of the paper's Figs. 4-6.

    Left: the position residual (µrad or mrad); right: the torque residual (N m); time in
    seconds since the log's first sample. With thresholds, the calibrated bounds are dashed
    lines, samples beyond them red, the onset of each detected fault and alarm a vertical
    line, and the title carries the verdict.
    """

    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.plot import save_residual_plot
    from tdofdi_cli.thresholds import load_thresholds

    settings = pop_settings(kwargs)
    th_path = thresholds_file(thresholds_path, settings, "bounds")
    th = load_thresholds(th_path) if th_path is not None else None
    refuse_overwriting_inputs(
        {"-o": output}, settings, [log], ("the thresholds file", th_path), thresholds=th
    )
    analysis = Analysis(settings, thresholds=th)
    jlog = analysis.read(log)
    for w in jlog.warnings:
        warn(f"{log}: {w}")
    if th is not None:
        result = analysis.detect(jlog, raise_errors=True, whole=True)  # a figure of all of it
        res, report = result.residuals, result.report
    else:
        res, report = analysis.residuals(jlog, detection=True), None
    assert res is not None
    title = "stdin" if log == "-" else log
    with output_file(output, binary=True) as out:
        save_residual_plot(out, res, th, report, title=title)
    note(f"figure written to {output}")
