"""``tdofdi calibrate``: residual thresholds from fault-free logs."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import click

from tdofdi_cli.cli.common import (
    note,
    output_file,
    progress,
    refuse_overwriting_inputs,
    thresholds_file,
    warn,
)
from tdofdi_cli.cli.options import (
    SettingsCommand,
    all_observer_options,
    calibrate_options,
    cluster_options,
    pop_settings,
    verbosity_options,
)
from tdofdi_cli.wallclock import plural

if TYPE_CHECKING:
    from tdofdi_cli.thresholds import Thresholds


@click.command("calibrate", cls=SettingsCommand)
@click.argument("logs", nargs=-1, type=str)
@click.option(
    "-o",
    "--output",
    default=None,
    metavar="THRESHOLDS",
    help="Thresholds file to write (default: the settings file's thresholds, "
    "else thresholds.json).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing thresholds file.")
@calibrate_options
@cluster_options
@all_observer_options
@verbosity_options
def command(logs: tuple[str, ...], output: str | None, force: bool, **kwargs: Any) -> None:
    """Compute residual thresholds from fault-free LOGS.

    LOGS default to the settings file's calibration_logs. Writes a JSON file with lower and
    upper bounds per residual component, the configuration that produced them (model and its
    hash, joints, sample time, gains, terms, delay compensation, velocity source), the
    calibration statistics, and a leave-one-out check: how many alarms each log would raise
    with thresholds from the others (by detection's own rule).
    """
    from pathlib import Path

    from tdofdi_cli.errors import BadOptions
    from tdofdi_cli.parallel import calibration_runs
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.thresholds import CalibrationRun, save_thresholds

    settings = pop_settings(kwargs)
    paths = list(logs) or settings.calibration_paths()
    if not paths:
        raise BadOptions(
            "no calibration logs: give LOG arguments or calibration_logs in tdofdi.toml"
        )
    if "-" in paths and len(paths) > 1:
        raise BadOptions("stdin (-) can only be the only log")
    target = thresholds_file(output, settings, "write")
    assert target is not None
    refuse_overwriting_inputs({"-o": target}, settings, paths)
    if Path(target).exists() and not force:
        raise BadOptions(f"{target} exists; use --force to overwrite it")
    analysis = Analysis(settings)

    with progress(paths, "calibrating") as items:
        ticks = iter(items)  # one tick per log read (here, or on a cluster as tasks finish)

        def on_log(run: CalibrationRun) -> None:
            next(ticks, None)
            for w in run.log.warnings:
                warn(f"{run.path}: {w}")

        th = analysis.calibrate(calibration_runs(analysis, paths), on_log=on_log)
    with output_file(target, force=True) as out:
        out.write(save_thresholds(th))
    note(
        f"thresholds from {plural(len(paths), 'log')} ({th.statistics['samples']} samples, "
        f"method {th.method}, margin {th.margin:g}) written to {target}"
    )
    _tell(th, len(paths))


def _tell(th: Thresholds, logs: int) -> None:
    """What the user should know of the thresholds made from ``logs`` logs, on stderr: the
    friction identified, the false alarms to expect, the leave-one-out check and the logs
    it finds standing out."""
    fit = th.friction_fit
    if fit is not None:
        parts = [
            f"{j} F_c {c:.3g} N m, B {b:.3g} N m s/rad"
            if ok
            else f"{j} none (did not move both ways)"
            for j, c, b, ok in zip(th.joints, fit.coulomb, fit.viscous, fit.identified)
        ]
        note("joint friction identified: " + "; ".join(parts))
    rate = th.statistics.get("expected_false_alarms_per_hour")
    if rate is not None:
        note(
            f"expected false alarms: {rate:.3g} per hour of logs like these "
            f"(target: one in {th.statistics['false_alarm_target_hours']:g} h before the margin)"
        )
    if th.leave_one_out:
        for x in th.leave_one_out:
            note(
                f"leave-one-out: {x['log']}: {plural(x['alarms'], 'alarm')} with thresholds "
                "from the others"
            )
        outliers = [x for x in th.leave_one_out if x.get("outlier")]
        bad = [x for x in th.leave_one_out if x["alarms"] and not x.get("outlier")]
        for x in outliers:
            warn(
                f"{x['log']} stands out from the other calibration logs "
                f"({', '.join(x['stands_out'])} up to {x['peak_over_threshold']:.3g} times their "
                "bounds): likely a fault, not a fault-free run; drop it and calibrate again"
            )
        if bad:
            warn(
                f"{len(bad)} of {logs} logs would raise alarms with thresholds from the "
                "others: add more varied fault-free runs, or raise --margin"
            )
    else:
        warn("one calibration log: no leave-one-out check of the false-alarm risk is possible")
