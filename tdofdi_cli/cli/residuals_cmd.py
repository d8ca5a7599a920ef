"""``tdofdi residuals``: the residual vector (31) of a log as CSV."""

from __future__ import annotations

from typing import Any

import click

from tdofdi_cli.cli.common import output_file, refuse_overwriting_inputs, thresholds_file, warn
from tdofdi_cli.cli.options import (
    SettingsCommand,
    all_observer_options,
    pop_settings,
    verbosity_options,
)


@click.command("residuals", cls=SettingsCommand)
@click.argument("log", type=str)
@click.option(
    "-o",
    "--output",
    "output",
    default=None,
    metavar="OUT",
    help="Residual file to write: MCAP for a .mcap name (residuals as JSON channels, as "
    "detect --residuals-out writes), CSV otherwise (default: CSV on stdout).",
)
@click.option(
    "--thresholds",
    "thresholds_path",
    default=None,
    metavar="FILE",
    help="Thresholds from tdofdi calibrate: the residuals of their model and observer "
    "settings, as detect computes them (with --friction fit, the friction they identified).",
)
@all_observer_options
@verbosity_options
def command(log: str, output: str | None, thresholds_path: str | None, **kwargs: Any) -> None:
    """Compute the residuals of LOG (a path, or - for a CSV log on stdin).

    Writes CSV: time, then r_pos.<joint> (rad) and r_tau.<joint> (N m) for every joint in
    model order. Samples without a residual (warm-up, gaps) have empty fields.
    """
    from tdofdi_cli.export import export_format, write_residuals_csv, write_residuals_mcap
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.thresholds import check_match, load_thresholds

    settings = pop_settings(kwargs)
    thresholds_path = thresholds_file(thresholds_path, settings, "given")
    th = load_thresholds(thresholds_path) if thresholds_path is not None else None
    refuse_overwriting_inputs(
        {"-o": output}, settings, [log], ("the thresholds file", thresholds_path), thresholds=th
    )
    analysis = Analysis(settings, thresholds=th)
    if th is not None:  # options that differ from the thresholds' are refused, as by detect
        check_match(th, analysis.model, analysis.config)
    jlog = analysis.read(log, stream=True)  # a long CSV: its values block by block
    for w in jlog.warnings:
        warn(f"{log}: {w}")
    # block after block for a long log (bounded memory), the same text either way
    pieces = analysis.residual_pieces(jlog)
    if output is not None and export_format(output) == "mcap":
        with output_file(output, binary=True) as out:
            write_residuals_mcap(
                ((r, r.values) for r in pieces),
                out,
                joints=analysis.model.joints,
                sample_time=jlog.sample_time,
            )
        return
    with output_file(output) as out:
        write_residuals_csv(pieces, out)
