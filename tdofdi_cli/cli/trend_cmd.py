"""``tdofdi trend``: which joint is wearing out, from the history ``detect --history`` keeps."""

from __future__ import annotations

import sys
from typing import Any

import click

from tdofdi_cli.cli.common import output_file, refuse_overwriting_inputs
from tdofdi_cli.cli.options import (
    SettingsCommand,
    config_option,
    pop_settings,
    scope_options,
    verbosity_options,
)
from tdofdi_cli.settings import TREND


def _since(ctx: click.Context, param: click.Parameter, value: str | None) -> float | None:
    """A date or a date and time (ISO 8601; UTC unless it says otherwise), s since the epoch."""
    import datetime as dt

    if value is None:
        return None
    try:
        when = dt.datetime.fromisoformat(value.replace("Z", "+00:00"))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not a date (YYYY-MM-DD[THH:MM[:SS]])") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.timezone.utc)
    return when.timestamp()


@click.command("trend", cls=SettingsCommand)
@click.argument("history_path", metavar="[HISTORY]", required=False)
@click.option("--joint", default=None, metavar="NAME", help="Only this joint.")
@click.option(
    "--since",
    callback=_since,
    default=None,
    metavar="DATE",
    help="Only logs from DATE on (ISO 8601, e.g. 2026-11-01; UTC unless it says otherwise).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json", "jsonl", "csv"]),
    default=None,
    help="table (for people), json (one array), jsonl (one object per cell, joint and "
    "figure and line), csv. Default: table on a terminal, jsonl otherwise.",
)
@click.option(
    "--plot",
    "plot_path",
    default=None,
    metavar="FILE.png",
    help="Also write a PNG: one panel per joint, each figure over its limit against the date.",
)
@scope_options(TREND, only=("cell",))
@config_option
@verbosity_options
def command(
    history_path: str | None,
    joint: str | None,
    since: float | None,
    fmt: str | None,
    plot_path: str | None,
    **kwargs: Any,
) -> None:
    """Trends of the condition figures in HISTORY (default: the settings file's history).

    For each cell, joint and figure (friction_coulomb, friction_viscous, error_rms,
    error_p99, peak_over_bound) over the logs detect --history recorded: the latest value,
    the baseline (the median of the first --trend-days), the robust slope per day over the
    last --trend-days with its standard error, whether the figure is rising, its limit
    (the baseline times --trend-limit; 1 for peak_over_bound) and when the fitted line
    reaches it. Without --cell, every cell. Logs recorded with other thresholds are
    trended apart.

    Exit status: 0 nothing trends, 1 a joint's figure is rising, 2 an error.
    """
    from tdofdi_cli import history
    from tdofdi_cli.errors import BadOptions, ExitStatus
    from tdofdi_cli.trend import TRENDED, render, trends

    settings = pop_settings(kwargs)
    path = history_path or settings.history
    if path is None:
        raise BadOptions('no history: give HISTORY, or history = "..." in the settings file')
    refuse_overwriting_inputs([("--plot", plot_path)], settings, [], ("the history", path))
    fmt = fmt or ("table" if sys.stdout.isatty() else "jsonl")
    cell = settings.cell if "cell" in settings.given else None
    with history.connect(path, create=False) as db:
        found_series = history.series(db, TRENDED, cell=cell, joint=joint, since=since)
    found = trends(found_series, settings.trend_days, settings.trend_limit)
    if plot_path is not None:
        from tdofdi_cli.trendplot import save_trend_plot

        with output_file(plot_path, binary=True) as fh:
            save_trend_plot(fh, found, found_series, settings.trend_limit)
    click.echo(render(found, fmt), nl=False)
    sys.exit(ExitStatus.FAULT if any(t.trending for t in found) else ExitStatus.OK)
