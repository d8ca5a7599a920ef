"""``tdofdi residuals``: the residual vector (31) of a log as CSV."""

from __future__ import annotations

import click

from tdofdi_cli.cli.common import output_file, warn
from tdofdi_cli.cli.options import all_observer_options, pop_settings


@click.command("residuals")
@click.argument("log", type=str)
@click.option(
    "-o",
    "--output",
    "output",
    default=None,
    metavar="OUT",
    help="Residual CSV to write (default: stdout).",
)
@all_observer_options
def command(log: str, output: str | None, **kwargs) -> None:
    """Compute the residuals of LOG (a path, or - for a CSV log on stdin).

    Writes CSV: time, then r_pos.<joint> (rad) and r_tau.<joint> (N m) for every joint in
    model order. Samples without a residual (warm-up, gaps) have empty fields.
    """
    from tdofdi_cli.export import write_residuals_csv
    from tdofdi_cli.pipeline import log_residuals, open_log

    settings = pop_settings(kwargs)
    model = settings.load_model()
    jlog = open_log(log, settings, model)
    for w in jlog.warnings:
        warn(f"{log}: {w}")
    res = log_residuals(jlog, settings, model, detection=False)
    with output_file(output) as out:
        write_residuals_csv(res, out)
