"""``tdofdi calibrate``: residual thresholds from fault-free logs."""

from __future__ import annotations

import click

from tdofdi_cli.cli.common import note, output_file, progress, warn
from tdofdi_cli.cli.options import all_observer_options, pop_settings


@click.command("calibrate")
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
@click.option(
    "--method",
    type=click.Choice(["extremes", "quantile"]),
    default="extremes",
    show_default=True,
    help="extremes: observed extremes pushed out by the margin (the paper's); "
    "quantile: the --quantile quantiles pushed out by the margin.",
)
@click.option(
    "--margin",
    type=float,
    default=0.25,
    show_default=True,
    help="Added to each bound, as a fraction of the component's observed range.",
)
@click.option(
    "--quantile", type=float, default=None, help="Quantile for --method quantile (default 0.999)."
)
@click.option(
    "--encoder-resolution",
    type=float,
    default=None,
    metavar="RAD",
    help="Encoder resolution at the joint; bounds are never tighter than what it "
    "makes unavoidable. Default: estimated from the logs.",
)
@all_observer_options
def command(logs, output, force, method, margin, quantile, encoder_resolution, **kwargs) -> None:
    """Compute residual thresholds from fault-free LOGS.

    LOGS default to the settings file's calibration_logs. Writes a JSON file with lower and
    upper bounds per residual component, the configuration that produced them (model and its
    hash, joints, sample time, gains, terms, delay compensation, velocity source), the
    calibration statistics, and a leave-one-out check: how many alarms each log would raise
    with thresholds from the others.
    """
    from pathlib import Path

    import numpy as np

    from tdofdi_cli.errors import BadOptions
    from tdofdi_cli.pipeline import calibration_run
    from tdofdi_cli.thresholds import calibrate, save_thresholds

    settings = pop_settings(kwargs)
    paths = list(logs) or settings.calibration_paths()
    if not paths:
        raise BadOptions(
            "no calibration logs: give LOG arguments or calibration_logs in tdofdi.toml"
        )
    if "-" in paths and len(paths) > 1:
        raise BadOptions("stdin (-) can only be the only log")
    target = output or settings.thresholds or "thresholds.json"
    if Path(target).exists() and not force:
        raise BadOptions(f"{target} exists; use --force to overwrite it")
    if any(p != "-" and Path(p).resolve() == Path(target).resolve() for p in paths):
        raise BadOptions(f"{target} is one of the logs; not overwriting it")
    model = settings.load_model()
    runs = []
    with progress(paths, "calibrating") as items:
        for path in items:
            run = calibration_run(path, settings, model)
            for w in run.log.warnings:
                warn(f"{path}: {w}")
            runs.append(run)
    res = None if encoder_resolution is None else np.full(model.n, encoder_resolution)
    th = calibrate(
        runs,
        model,
        settings.observer_config(),
        method=method,
        margin=margin,
        quantile=quantile,
        resolution=res,
    )
    with output_file(target, force=True) as out:
        out.write(save_thresholds(th))
    note(
        f"thresholds from {len(runs)} logs ({th.statistics['samples']} samples) written to {target}"
    )
    if th.leave_one_out:
        bad = [x for x in th.leave_one_out if x["alarms"]]
        for x in th.leave_one_out:
            note(f"leave-one-out: {x['log']}: {x['alarms']} alarms with thresholds from the others")
        if bad:
            warn(
                f"{len(bad)} of {len(runs)} logs would raise alarms with thresholds from the "
                "others: add more varied fault-free runs, or raise --margin"
            )
    else:
        warn("one calibration log: no leave-one-out check of the false-alarm risk is possible")
