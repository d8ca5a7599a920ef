"""Options shared by the commands, each defined and documented once.

Shared options default to ``None`` so that :func:`settings_from` can tell what the user typed
from what the settings file or the defaults provide.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click


def _gains(ctx: click.Context, param: click.Parameter, value: str | None):
    if value is None:
        return None
    try:
        gains = tuple(float(x) for x in value.split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not a number or a comma-separated list") from None
    for k in gains:
        if not 0.0 < k < 2.0:
            raise click.BadParameter(f"{k:g} is out of range: observer gains need 0 < k < 2")
    return gains


def _joints(ctx: click.Context, param: click.Parameter, value: str | None):
    if value is None:
        return None
    names = tuple(x.strip() for x in value.split(",") if x.strip())
    if not names:
        raise click.BadParameter("give at least one joint name")
    return names


def _positive(ctx: click.Context, param: click.Parameter, value: float | None):
    if value is not None and value <= 0:
        raise click.BadParameter(f"{value:g} is not a positive number of seconds")
    return value


model_options_list = [
    click.option(
        "--config",
        type=click.Path(dir_okay=False),
        default=None,
        help="Settings file (TOML). Default: ./tdofdi.toml when present.",
    ),
    click.option(
        "--robot",
        default=None,
        help="Built-in nominal model. Default: puma560, or for detect and plot the model the "
        "thresholds were calibrated with.",
    ),
    click.option(
        "--urdf",
        type=click.Path(dir_okay=False),
        default=None,
        help="Nominal model from a URDF file instead of a built-in robot.",
    ),
    click.option(
        "--joints",
        callback=_joints,
        default=None,
        metavar="A,B,...",
        help="Joints the log carries, in this order; the model's other joints are locked. "
        "Default: all movable joints.",
    ),
]

observer_options_list = [
    click.option(
        "--dynamics",
        type=click.Choice(["gravity", "full", "none"]),
        default=None,
        help="Terms of n̂ in h_d: gravity only (the paper), full non-linear effects, or none. "
        "Default: gravity.",
    ),
    click.option(
        "--inertia",
        type=click.Choice(["diagonal", "full"]),
        default=None,
        help="M̂ in B_d and B_d*: its diagonal (the paper) or the full matrix. Default: diagonal.",
    ),
    click.option(
        "--k1",
        callback=_gains,
        default=None,
        metavar="K[,K...]",
        help="Observer gain K1, one value or one per joint, 0 < k < 2. Default: 1.0.",
    ),
    click.option(
        "--k2",
        callback=_gains,
        default=None,
        metavar="K[,K...]",
        help="Observer gain K2, one value or one per joint, 0 < k < 2. Default: 1.0.",
    ),
    click.option(
        "--delay-compensation/--no-delay-compensation",
        "delay_compensation",
        default=None,
        help="Keep (default) or drop the time-delayed estimate of eq. (21); without it the "
        "observer is the paper's baseline.",
    ),
    click.option(
        "--velocity",
        type=click.Choice(["difference", "logged"]),
        default=None,
        help="Velocity source: backward difference of positions, eq. (12) (default), or the "
        "log's velocities.",
    ),
    click.option(
        "--implementation",
        type=click.Choice(["batch", "reference"]),
        default=None,
        help="batch (default): h_d and B_d at the measured state, whole log at once; the "
        "residual then does not depend on the gains (eq. 24 holds exactly). reference: eq. "
        "(19) literally, sample by sample (slow; for verification).",
    ),
    click.option(
        "--sample-time",
        type=float,
        callback=_positive,
        default=None,
        metavar="T",
        help="Sample time in seconds. Default: estimated from the log's timestamps.",
    ),
]

log_options_list = [
    click.option(
        "--position-topic",
        default=None,
        help="Topic with sensor_msgs/JointState positions (MCAP and bags). Default: detected.",
    ),
    click.option(
        "--torque-topic",
        default=None,
        help="Topic with the commanded torques (MCAP and bags). Default: detected.",
    ),
    click.option(
        "--time-source",
        type=click.Choice(["header", "log"]),
        default=None,
        help="Timestamps from message header stamps (default) or from log/receive times.",
    ),
    click.option(
        "--torque-pairing",
        type=click.Choice(["next", "previous"]),
        default=None,
        help="Pair each position sample with the first command published at or after it "
        "(next, default: the command computed from that sample) or the last one before it.",
    ),
    click.option(
        "--columns",
        default=None,
        metavar="ROLE=NAME,...",
        help="Column mapping of a CSV log in another layout: ROLE is time, pos, tau, vel or "
        "time_unit (s, ms, us, ns); pos/tau/vel name patterns use {joint} (model name), {i} "
        "(0-based) or {n} (1-based), e.g. time=stamp,time_unit=ns,pos=q{n},tau=u{n}. "
        "Default: the INTERFACE layout, or a UR RTDE recording when recognised.",
    ),
]


def _stack(options: list[Callable]) -> Callable:
    def decorator(f: Callable) -> Callable:
        for opt in reversed(options):
            f = opt(f)
        return f

    return decorator


model_options = _stack(model_options_list)
observer_options = _stack(observer_options_list)
log_options = _stack(log_options_list)


def all_observer_options(f: Callable) -> Callable:
    """Model, observer and log options: what every command that runs the observer takes."""
    return model_options(observer_options(log_options(f)))


SETTING_KEYS = (
    "robot",
    "urdf",
    "joints",
    "dynamics",
    "inertia",
    "k1",
    "k2",
    "delay_compensation",
    "velocity",
    "implementation",
    "sample_time",
    "position_topic",
    "torque_topic",
    "time_source",
    "torque_pairing",
    "columns",
)


def pop_settings(kwargs: dict[str, Any], **extra: Any):
    """Remove the shared options from a command's kwargs and resolve them into Settings."""
    from tdofdi_cli.settings import resolve_settings

    given = {k: kwargs.pop(k, None) for k in SETTING_KEYS}
    given.update(extra)
    return resolve_settings(given, kwargs.pop("config", None))


def _report_format(ctx: click.Context, param: click.Parameter, value: str | None) -> str:
    """Default: the table for people on a terminal, JSON lines in a pipe."""
    import sys

    return value or ("table" if sys.stdout.isatty() else "jsonl")


# The report formats of detect and demo (tdofdi_cli.report renders them).
report_format_option = click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json", "jsonl", "csv"]),
    default=None,
    callback=_report_format,
    help="Report format: table (for people; one row per joint), json (one array), jsonl (one "
    "object per log and line), csv (one row per fault). Default: table on a terminal, jsonl "
    "otherwise.",
)
