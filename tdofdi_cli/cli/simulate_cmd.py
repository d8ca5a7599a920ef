"""``tdofdi simulate``: a closed-loop run of a simulated robot, with injected faults, as a log."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import click

from tdofdi_cli.cli.common import (
    note,
    output_file,
    refuse_overwriting_inputs,
    show_progress,
    warn,
)
from tdofdi_cli.cli.options import (
    SettingsCommand,
    model_options,
    pop_settings,
    setting_option,
    verbosity_options,
)
from tdofdi_cli.settings import nonnegative_finite, positive_finite

_FORMATS = ["csv", "mcap", "bag", "rosbag2-sqlite3", "rosbag2-mcap"]


def _floats(
    count: int | None = None,
) -> Callable[[click.Context, click.Parameter, str | None], tuple[float, ...] | None]:
    def parse(
        ctx: click.Context, param: click.Parameter, value: str | None
    ) -> tuple[float, ...] | None:
        if value is None:
            return None
        try:
            vals = tuple(float(x) for x in value.split(","))
            if not all(math.isfinite(v) for v in vals):
                raise ValueError
        except ValueError:
            raise click.BadParameter(
                f"{value!r} is not a comma-separated list of finite numbers"
            ) from None
        if count is not None and len(vals) != count:
            raise click.BadParameter(f"give {count} comma-separated numbers, not {len(vals)}")
        return vals

    return parse


def _faults(ctx: click.Context, param: click.Parameter, value: tuple[str, ...]) -> tuple[Any, ...]:
    from tdofdi_cli.simulate import FaultSpecError, parse_fault

    try:
        return tuple(parse_fault(spec) for spec in value)
    except FaultSpecError as err:
        raise click.BadParameter(str(err)) from None


def _wears(ctx: click.Context, param: click.Parameter, value: tuple[str, ...]) -> tuple[Any, ...]:
    from tdofdi_cli.simulate.wear import WearSpecError, parse_wear

    try:
        return tuple(parse_wear(spec) for spec in value)
    except WearSpecError as err:
        raise click.BadParameter(str(err)) from None


def _checked(rule: Callable[[Any], float]) -> Callable[..., float | None]:
    """An option callback applying one of the settings table's number rules."""

    def callback(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
        if value is None:
            return None
        try:
            return rule(value)
        except ValueError as err:
            raise click.BadParameter(str(err)) from None

    return callback


_nonneg = _checked(nonnegative_finite)
_positive = _checked(positive_finite)


@click.command("simulate", cls=SettingsCommand)
@click.option(
    "-o",
    "--output",
    required=True,
    metavar="OUT",
    help="Log to write; the format follows the name: *.csv, *.mcap (ROS 2), *.bag "
    "(ROS 1), or a ROS 2 bag folder with --format.",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(_FORMATS),
    default=None,
    help="Output format (default: from the name of OUT).",
)
@click.option(
    "--fault",
    "faults",
    multiple=True,
    callback=_faults,
    metavar="SPEC",
    help="Inject a fault, KIND:JOINT:MODE[=VALUE]@START[-END] (repeatable); JOINT a "
    "name or 1-based index, times in s after the first sample. sensor: bias=RAD, "
    "drift=RAD/S, freeze; actuator: null, scale=FACTOR, offset=NM, ramp=NM/S (the offset "
    "reached over S s), push=NM/S (an external torque rising over S s, falling over the S s "
    "before END), e.g. actuator:2:ramp=40/0.3@2.0.",
)
@click.option(
    "--truth",
    default=None,
    metavar="FILE.json",
    help="Write the injected faults (joint, type, onset_offset, ...) as JSON.",
)
@click.option("--force", is_flag=True, help="Overwrite existing output files.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the noise.")
@model_options
@click.option(
    "--q0",
    callback=_floats(),
    default=None,
    metavar="Q[,Q...]",
    help="Start configuration, rad, one per joint. Default: the paper's "
    "[pi/2, -2pi/3, pi/6, -pi/2, pi/2, 0] for 6 joints.",
)
@click.option(
    "--dq",
    callback=_floats(),
    default=None,
    metavar="D[,D...]",
    help="Motion, rad, one per joint. Default: the paper's [pi/4, pi/4, -pi/4, 0, -pi/2, pi/2].",
)
@click.option(
    "--duration",
    type=float,
    callback=_positive,
    default=None,
    help="Motion time of the quintic trajectory, s. Default: 5 (the paper).",
)
@click.option(
    "--settle",
    type=float,
    callback=_nonneg,
    default=None,
    help="Time the controller holds q0 before the recording starts, s (no switch-on "
    "transient in the log). Default: 0.25.",
)
@click.option(
    "--hold",
    type=float,
    callback=_nonneg,
    default=None,
    help="Time at rest at the goal after the motion, s. Default: 0.",
)
@click.option(
    "--back",
    is_flag=True,
    default=None,
    help="Then back to --q0 along the same motion, and --hold s at rest again (a cycle of a "
    "production program: every joint moves both ways).",
)
@setting_option("sample_time")
@click.option(
    "--natural-frequency",
    type=float,
    callback=_positive,
    default=None,
    help="Closed-loop natural frequency w_n of the computed-torque PD, rad/s "
    "(Kp = w_n^2, Kd = 2 zeta w_n). Default: 25.",
)
@click.option(
    "--damping-ratio",
    type=float,
    callback=_positive,
    default=None,
    help="Damping ratio zeta of the PD. Default: 1 (critical).",
)
@click.option(
    "--payload-mass",
    type=float,
    callback=_nonneg,
    default=None,
    help="Payload on the last link that the nominal model lacks, kg. Default: 1.",
)
@click.option(
    "--payload-com",
    callback=_floats(3),
    default=None,
    metavar="X,Y,Z",
    help="Payload centre of mass in the last frame (the flange), m. Default: 0,0,0.1.",
)
@click.option(
    "--friction/--no-friction",
    default=None,
    help="Joint friction of the true robot: viscous plus smoothed Coulomb, from the "
    "URDF's <dynamics damping friction> (default: on).",
)
@click.option(
    "--armature-error",
    type=float,
    default=None,
    help="Relative error of the true reflected rotor inertia (0.1: 10% more). Default: 0.",
)
@click.option(
    "--encoder-resolution",
    type=float,
    callback=_nonneg,
    default=None,
    help="Quantisation of the position readings at the joint, rad (0: none). Default: 1e-6.",
)
@click.option(
    "--position-noise",
    type=float,
    callback=_nonneg,
    default=None,
    help="Standard deviation of white position noise, rad. Default: 0.",
)
@click.option(
    "--torque-noise",
    type=float,
    callback=_nonneg,
    default=None,
    help="Standard deviation of white noise on the delivered torque, N m. Default: 0.05.",
)
@click.option(
    "--log-velocity",
    is_flag=True,
    default=None,
    help="Also log velocities (a drive's estimate: true velocity plus noise).",
)
@click.option(
    "--velocity-noise",
    type=float,
    callback=_nonneg,
    default=None,
    help="Standard deviation of the logged velocities' noise, rad/s. Default: 0.001.",
)
@click.option(
    "--log-every",
    callback=lambda ctx, param, value: _log_every(value),
    default=None,
    metavar="N[,M...]",
    help="Log every N-th controller period (the controller runs at --sample-time); "
    "several values (5,6) draw each logged step at random among them, like a PC-side "
    "logger at a fraction of the controller's rate. Default: 1 (every period).",
)
@click.option(
    "--recorder",
    default=None,
    metavar="SPEC",
    help="Write the log as a host recorder would (tdofdi_cli/simulate/recorder.py): "
    "KEY=VALUE,... of rate (Hz, 0: every period), latency (s), jitter (logger periods), "
    "late, late_periods, repeats, drops, gaps_per_minute, gap_seconds (LO/HI), chunk, "
    "shuffle, decimals, torque_decimals, stamp_resolution (s), drift_ppm; 'random' first "
    "draws the others from the whole class with --seed, e.g. 'random' or "
    "'rate=100,jitter=0.2,decimals=4'. Host stamps are epoch times; --truth gives the "
    "faults' onsets in the written log's time.",
)
@click.option(
    "--ideal",
    is_flag=True,
    help="True robot = nominal model: no payload, friction, noise or quantisation "
    "(options given explicitly still apply).",
)
@click.option(
    "--day",
    type=float,
    callback=_nonneg,
    default=None,
    metavar="D",
    help="The log is day D of a daily sequence (condition monitoring): it starts D days "
    "after --start-time (1.7e9 by default, for CSV too), and --wear is that day's.",
)
@click.option(
    "--wear",
    "wears",
    multiple=True,
    callback=_wears,
    metavar="SPEC",
    help="Slow wear of the true robot, JOINT:FIGURE=RATE@DAY (repeatable): its friction "
    "coefficient FIGURE (coulomb or viscous) grows by RATE of its value a day from day DAY, "
    "e.g. joint2:coulomb=0.01@20 (1 % a day from day 20); --truth records it.",
)
@click.option(
    "--friction-scale",
    type=float,
    callback=_positive,
    default=None,
    metavar="F",
    help="The true robot's joint friction times F, every joint (a run-to-run variation: "
    "temperature, lubrication). Default: 1.",
)
@click.option(
    "--start-time",
    type=float,
    callback=_nonneg,
    default=None,
    help="Log time of the first sample, s since the epoch. Default: 0 for CSV, "
    "1.7e9 (2023-11-14) for MCAP and bags.",
)
@verbosity_options
def command(
    output: str,
    fmt: str | None,
    faults: tuple,
    truth: str | None,
    force: bool,
    seed: int,
    ideal: bool,
    start_time: float | None,
    recorder: str | None,
    day: float | None,
    wears: tuple[Any, ...],
    friction_scale: float | None,
    **kwargs: Any,
) -> None:
    """Simulate a robot arm under computed-torque control and write the log to OUT.

    The true robot differs from the nominal model (a payload, joint friction), its encoders
    quantise the positions, its actuators add torque noise; injected faults corrupt position
    readings (sensor) or delivered torques (actuator). The log holds the measured positions and
    the commanded torques, like a real controller's recording. Runs are deterministic for a
    given --seed.

    \b
    Example (the paper's sensor fault):
      tdofdi simulate -o drift.mcap --fault sensor:5:drift=0.1@2.0 --truth drift.json
    """
    from tdofdi_cli.simulate import SimConfig, simulate
    from tdofdi_cli.writers import DEFAULT_BAG_START, format_for, write_log

    settings = pop_settings(kwargs)
    fmt = format_for(output, fmt)
    refuse_overwriting_inputs({"-o": output, "--truth": truth}, settings, [])
    _refuse_existing(output, force)
    if truth is not None:
        _refuse_existing(truth, force)
    given = {k: v for k, v in kwargs.items() if v is not None}
    if settings.sample_time is not None:
        given["sample_time"] = settings.sample_time
    if start_time is None:  # a daily sequence has dates, whatever the format
        start_time = 0.0 if fmt == "csv" and day is None else DEFAULT_BAG_START
    import numpy as np

    from tdofdi_cli.model import NominalModel
    from tdofdi_cli.simulate.wear import DAY_SECONDS, worn_friction

    model = NominalModel.load(robot=settings.robot, urdf=settings.urdf, joints=settings.joints)
    start_time += (day or 0.0) * DAY_SECONDS
    wear_truth: list[dict[str, Any]] = []
    if wears or friction_scale is not None:
        from tdofdi_cli.errors import BadOptions

        if given.get("friction", not ideal) is False:
            raise BadOptions(
                "--wear and --friction-scale change the true robot's friction: "
                "not with --ideal or --no-friction"
            )
        viscous, coulomb = model.friction_coefficients
        viscous = np.asarray(given.get("viscous_friction", viscous), float)
        viscous, coulomb, wear_truth = worn_friction(
            wears, day or 0.0, model.joints, viscous, coulomb, friction_scale or 1.0
        )
        given.update(viscous_friction=tuple(viscous), coulomb_friction=tuple(coulomb))
    base = SimConfig.ideal if ideal else SimConfig
    config = base(
        robot=settings.robot,
        urdf=settings.urdf,
        joints=settings.joints,
        faults=faults,
        seed=seed,
        start_time=start_time,
        **given,
    )
    with ExitStack() as stack:
        result = simulate(config, model=model, progress=_progress(stack))
    for w in result.warnings:
        warn(w)
    if recorder is None:
        source: Any = result
        truth_text = result.truth_json()
        rows = result.samples
    else:
        from tdofdi_cli.simulate.recorder import recorded_run

        source, truth_text = recorded_run(result, recorder, seed)
        rows = source.samples
    if day is not None or wears or friction_scale is not None:
        import json

        record = json.loads(truth_text)
        record.update(day=day or 0.0, friction_scale=friction_scale or 1.0, wear=wear_truth)
        truth_text = json.dumps(record, indent=2) + "\n"
    write_log(source, output, fmt, overwrite=force)
    if truth is not None:
        with output_file(truth, force=force) as fh:
            fh.write(truth_text)
    how = "" if recorder is None else " as a host recorder wrote them"
    note(
        f"wrote {output} ({fmt}, {rows} samples{how}, controller at {result.sample_time:g} s, "
        f"{len(result.faults)} fault{'s' if len(result.faults) != 1 else ''})"
    )


def _log_every(value: str | None) -> tuple[int, ...] | None:
    if value is None:
        return None
    try:
        out = tuple(int(x) for x in value.split(","))
    except ValueError:
        out = ()
    if not out or any(x < 1 for x in out):
        raise click.BadParameter(f"expected whole numbers >= 1 separated by commas, not {value!r}")
    return out


def _refuse_existing(path: str, force: bool) -> None:
    from tdofdi_cli.errors import BadOptions
    from tdofdi_cli.outputs import is_device

    if is_device(path):  # /dev/null, a FIFO: written into, nothing is overwritten
        return
    if not force and (Path(path).exists() or Path(path).is_symlink()):
        raise BadOptions(f"{path} exists; use --force to overwrite it")


def _progress(stack: ExitStack) -> Callable[[int, int], None] | None:
    """A progress callback drawing a bar on stderr, on a terminal only (never under -q)."""
    if not show_progress():
        return None
    state: dict[str, Any] = {"bar": None, "done": 0}

    def update(done: int, total: int) -> None:
        if state["bar"] is None:
            state["bar"] = stack.enter_context(
                click.progressbar(length=total, label="simulating", file=sys.stderr)
            )
        state["bar"].update(done - state["done"])
        state["done"] = done

    return update
