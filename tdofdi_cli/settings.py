"""Settings: one declaration per setting; the command line over the settings file over defaults.

Every setting is one field of :class:`Settings`, declared with :func:`setting`: its name, type,
default, choices, validation (``coerce``) and help text, in one place. From that table come

- the click options of the commands (``tdofdi_cli.cli.options``, by ``scope``),
- the checks of the settings file (:func:`read_settings_file`),
- the checks of the core's configuration objects (``ObserverConfig`` calls :func:`check`),
- every default (:func:`default`): a default exists once, here.

A settings file (``--config FILE``, else the ``tdofdi.toml`` of the working directory or of
its nearest parent that has one, as git and ruff find theirs: :func:`find_config`) holds the
same keys as the options, with ``_`` for ``-``, plus ``thresholds`` and ``calibration_logs``::

    robot = "puma560"            # or: urdf = "robot.urdf"
    joints = ["joint1", "joint2"]
    k1 = 1.0                     # or one per joint: [1.0, 0.8, ...]
    margin = 0.5
    thresholds = "thresholds.json"
    calibration_logs = ["runs/healthy/*.mcap"]

Relative paths in the file are relative to the file's folder. Options given on the command
line override the file. An unknown key, a wrong type or a value out of range is a
:class:`BadSettings` that names the key. A table named after a command (``[detect]``,
``[simulate]``, ...) holds that command's own options (:func:`file_sections`; the CLI checks
them against the command's options).
"""

from __future__ import annotations

import glob
import logging
import math
import os
import sys
from collections.abc import Callable
from dataclasses import MISSING, Field, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from tdofdi_cli.anchor import ANCHOR, whole_anchors
from tdofdi_cli.errors import BadOptions, BadSettings

DEFAULT_CONFIG = "tdofdi.toml"

log = logging.getLogger(__name__)

# Scopes: which commands take a setting's option (cli/options.py groups them).
MODEL = "model"  # every command that loads the nominal model
OBSERVER = "observer"  # every command that runs the observer
LOG = "log"  # every command that reads a log
CALIBRATE = "calibrate"  # calibration only
CLUSTER = "cluster"  # the commands that can run their logs on a Dask cluster (detect, calibrate)
HISTORY = "history"  # the commands that read or write a history (detect, trend)
TREND = "trend"  # trend only
FILE = "file"  # the settings file only (the commands have their own options for these)


@dataclass(frozen=True)
class Spec:
    """What is declared about a setting besides its name and default."""

    help: str
    scope: str
    coerce: Callable[[Any], Any]
    choices: tuple[str, ...] | None = None
    metavar: str | None = None
    flag: str | None = None  # a boolean's --x/--no-x
    path: bool = False  # relative to the settings file's folder
    what: str = ""  # the type in words, for messages
    env: str | None = None  # an environment variable the option reads when not given


def setting(
    default: Any,
    *,
    help: str,
    scope: str,
    coerce: Callable[[Any], Any] | None = None,
    choices: tuple[str, ...] | None = None,
    metavar: str | None = None,
    flag: str | None = None,
    path: bool = False,
    what: str = "",
    env: str | None = None,
) -> Any:
    """A field of :class:`Settings` with its declaration."""
    if coerce is None:
        if choices is not None:
            coerce = _choice(choices)
            what = what or "one of " + ", ".join(choices)
        else:
            coerce = _string
            what = what or "a string"
    spec = Spec(help, scope, coerce, choices, metavar, flag, path, what, env)
    return field(default=default, metadata={"spec": spec})


# -- value checks (each raises ValueError with the reason; callers add the setting's name) --
def _string(value: Any) -> str:
    if not isinstance(value, str):
        raise ValueError("must be a string")
    return value


def _choice(choices: tuple[str, ...]) -> Callable[[Any], str]:
    def coerce(value: Any) -> str:
        if value not in choices:
            raise ValueError(f"must be one of {', '.join(choices)}, not {value!r}")
        return str(value)

    return coerce


def _number(value: Any) -> float:
    if isinstance(value, bool):
        raise ValueError(f"must be a number, not {value!r}")
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            raise ValueError(f"{value!r} is not a number") from None
    if not isinstance(value, (int, float)):
        raise ValueError(f"must be a number, not {value!r}")
    return float(value)


def positive_finite(value: Any) -> float:
    """A number > 0 that is finite (NaN and inf are refused)."""
    x = _number(value)
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"must be a positive finite number, not {x:g}")
    return x


def nonnegative_finite(value: Any) -> float:
    """A number >= 0 that is finite."""
    x = _number(value)
    if not (math.isfinite(x) and x >= 0):
        raise ValueError(f"must be a finite number >= 0, not {x:g}")
    return x


def _optional_positive(value: Any) -> float | None:
    return None if value is None else positive_finite(value)


# The controller periods tdofdi takes (s): a 1 MHz loop to a sample a minute. Outside, the
# grid arithmetic of the time base overflows or has nothing to work on.
SAMPLE_TIME_RANGE = (1e-6, 60.0)


def sample_time(value: Any) -> float:
    """A sample time in seconds within :data:`SAMPLE_TIME_RANGE`."""
    x = _number(value)
    lo, hi = SAMPLE_TIME_RANGE
    if not (math.isfinite(x) and lo <= x <= hi):
        raise ValueError(f"must be a positive finite number from {lo:g} to {hi:g} s, not {x:g}")
    return x


def _optional_sample_time(value: Any) -> float | None:
    return None if value is None else sample_time(value)


def _gains(value: Any) -> tuple[float, ...]:
    """One observer gain or one per joint (text ``1,0.8``, a number or a list), 0 < k < 2."""
    if isinstance(value, str):
        items: list[Any] = [v for v in value.split(",") if v.strip()]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        items = [value]
    if not items:
        raise ValueError("needs at least one value")
    gains = tuple(_number(v) for v in items)
    for k in gains:
        if not (0.0 < k < 2.0):
            raise ValueError(
                f"{k:g} is out of range: observer gains must satisfy 0 < k < 2 "
                "(eq. 27: F = I - K must have norm below 1)"
            )
    return gains


def _momentum_gains(value: Any) -> tuple[float, ...]:
    """K_O of the momentum observer, 1/s: one value or one per joint, each > 0 (the bound
    K_O T <= 1 is checked against the log's sample time, tdofdi_cli.momentum)."""
    if isinstance(value, str):
        items: list[Any] = [v for v in value.split(",") if v.strip()]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        items = [value]
    if not items:
        raise ValueError("needs at least one value")
    return tuple(positive_finite(v) for v in items)


def _names(value: Any) -> tuple[str, ...]:
    """Joint names: text ``a,b`` or a list of strings; at least one."""
    if isinstance(value, str):
        names = tuple(v.strip() for v in value.split(",") if v.strip())
    elif isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        names = tuple(v.strip() for v in value if v.strip())
    else:
        raise ValueError(f"must be a list of joint names, not {value!r}")
    if not names:
        raise ValueError("needs at least one joint name")
    return names


def _globs(value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise ValueError(f"must be a list of paths or globs, not {value!r}")


def _bool(value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"must be true or false, not {value!r}")
    return value


def _block_size(value: Any) -> int:
    """Rows per block: a whole number >= ANCHOR (the window statistics' anchor), rounded up
    to a multiple of it."""
    x = _number(value)
    if not (math.isfinite(x) and x == int(x) and x >= ANCHOR):
        raise ValueError(f"must be a whole number of rows >= {ANCHOR}, not {value!r}")
    return whole_anchors(int(x))


# The quantile ``--method quantile`` bounds at when ``quantile`` is not set.
DEFAULT_QUANTILE = 0.999


def _quantile(value: Any) -> float | None:
    if value is None:
        return None
    q = _number(value)
    if not 0.5 < q < 1:
        raise ValueError(f"must be between 0.5 and 1, not {q:g}")
    return q


# -- the table -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """Every setting of tdofdi, with its declaration (see the module docstring)."""

    # the nominal model
    robot: str | None = setting(
        None,
        scope=MODEL,
        metavar="NAME",
        help="Built-in nominal model: puma560, ur5e, ur10e or panda (sources in each URDF). "
        "Default: puma560, or for detect and plot the model the thresholds were calibrated "
        "with.",
    )
    urdf: str | None = setting(
        None,
        scope=MODEL,
        path=True,
        metavar="FILE",
        help="Nominal model from a URDF file instead of a built-in robot.",
    )
    joints: tuple[str, ...] | None = setting(
        None,
        scope=MODEL,
        coerce=_names,
        metavar="A,B,...",
        what="a list of joint names",
        help="Joints the log carries, in this order; the model's other joints are locked. "
        "Default: all movable joints.",
    )
    # the observer
    observer: str = setting(
        "momentum",
        scope=OBSERVER,
        choices=("momentum", "td"),
        help="The method: momentum, the generalized-momentum residual (De Luca and Mattone; "
        "full model, first-order lag 1/K_O, see --momentum-gain), which holds on logs as host "
        "recorders write them; or td, the paper's time-delayed observer. --dynamics, "
        "--inertia, --k1, --k2 and --delay-compensation are td's only.",
    )
    momentum_gain: tuple[float, ...] = setting(
        (15.0,),
        scope=OBSERVER,
        coerce=_momentum_gains,
        metavar="K[,K...]",
        what="a number or a list of numbers > 0 (1/s)",
        help="K_O of --observer momentum, 1/s, one value or one per joint; the residual "
        "follows an unmodelled torque with time constant 1/K_O (default 67 ms).",
    )
    dynamics: str = setting(
        "gravity",
        scope=OBSERVER,
        choices=("gravity", "full", "none"),
        help="Terms of n̂ in h_d: gravity only (the paper), full non-linear effects, or none.",
    )
    inertia: str = setting(
        "diagonal",
        scope=OBSERVER,
        choices=("diagonal", "full"),
        help="M̂ in B_d and B_d*: its diagonal (the paper) or the full matrix.",
    )
    k1: tuple[float, ...] = setting(
        (1.0,),
        scope=OBSERVER,
        coerce=_gains,
        metavar="K[,K...]",
        what="a number or a list of numbers, 0 < k < 2",
        help="Observer gain K1, one value or one per joint, 0 < k < 2.",
    )
    k2: tuple[float, ...] = setting(
        (1.0,),
        scope=OBSERVER,
        coerce=_gains,
        metavar="K[,K...]",
        what="a number or a list of numbers, 0 < k < 2",
        help="Observer gain K2, one value or one per joint, 0 < k < 2.",
    )
    delay_compensation: bool = setting(
        True,
        scope=OBSERVER,
        coerce=_bool,
        flag="--delay-compensation/--no-delay-compensation",
        what="true or false",
        help="Keep or drop the time-delayed estimate of eq. (21); without it the observer is "
        "the paper's baseline.",
    )
    velocity: str = setting(
        "difference",
        scope=OBSERVER,
        choices=("difference", "logged"),
        help="Velocity source: backward difference of positions, eq. (12), or the log's "
        "velocities.",
    )
    friction: str = setting(
        "fit",
        scope=OBSERVER,
        choices=("none", "urdf", "fit"),
        help="Joint friction in n̂: none (the paper's: friction is left to the disturbance δ), "
        "urdf (the URDF's <dynamics damping friction>: viscous plus Coulomb with a smooth "
        "sign) or fit (the same law, its coefficients identified by calibrate from the "
        "fault-free logs, none for joints that did not move both ways; detect, plot and "
        "residuals --thresholds take them from the thresholds; none before calibration).",
    )
    implementation: str = setting(
        "batch",
        scope=OBSERVER,
        choices=("batch", "reference"),
        help="batch: h_d and B_d at the measured state, whole log at once; the residual then "
        "does not depend on the gains (eq. 24 holds exactly). reference: eq. (19) literally, "
        "sample by sample (slow; for verification).",
    )
    block_size: int = setting(
        65536,
        scope=OBSERVER,
        coerce=_block_size,
        metavar="ROWS",
        what=f"a whole number of rows >= {ANCHOR}",
        help="Samples per block (detect, residuals): a log longer than this is observed and "
        "detected block by block, with the observer's and the channels' state carried across "
        "block edges, so that memory depends on the block, not on the log's length; the "
        f"results are those of the whole log. Rounded up to a multiple of {ANCHOR}.",
    )
    sample_time: float | None = setting(
        None,
        scope=OBSERVER,
        coerce=_optional_sample_time,
        metavar="T",
        what="a positive number of seconds (from {:g} to {:g})".format(*SAMPLE_TIME_RANGE),
        help="Sample time (the controller period) in seconds. Default: estimated from the "
        "log's timestamps (simulate: 0.001).",
    )
    # reading logs
    position_topic: str | None = setting(
        None,
        scope=LOG,
        metavar="TOPIC",
        help="Topic with sensor_msgs/JointState positions (MCAP and bags). Default: detected.",
    )
    torque_topic: str | None = setting(
        None,
        scope=LOG,
        metavar="TOPIC",
        help="Topic with the commanded torques (MCAP and bags). Default: detected.",
    )
    time_source: str = setting(
        "header",
        scope=LOG,
        choices=("header", "log"),
        help="Timestamps from message header stamps or from log/receive times.",
    )
    torque_pairing: str = setting(
        "next",
        scope=LOG,
        choices=("next", "previous"),
        help="Pair each position sample with the first command published at or after it "
        "(next: the command computed from that sample) or the last one before it.",
    )
    columns: str | None = setting(
        None,
        scope=LOG,
        metavar="ROLE=NAME,...",
        help="Column mapping of a CSV log in another layout: ROLE is time, pos, tau, vel or "
        "time_unit (s, ms, us, ns); pos/tau/vel name patterns use {joint} (model name), {i} "
        "(0-based) or {n} (1-based), e.g. time=stamp,time_unit=ns,pos=q{n},tau=u{n}. "
        "Default: the INTERFACE layout, or a UR RTDE recording when recognised.",
    )
    time_unit: str = setting(
        "auto",
        scope=LOG,
        choices=("auto", "s", "ms", "us", "ns"),
        help="Unit of a CSV log's time column. auto: seconds for numbers with fractions; "
        "whole numbers recognised from their magnitude and steps (epoch or relative ns, us, "
        "ms); a column counting samples (0, 1, 2, ...) needs --sample-time.",
    )
    # calibration
    method: str = setting(
        "peak",
        scope=CALIBRATE,
        choices=("peak", "tail", "extremes", "quantile"),
        help="peak: the largest magnitude each statistic reached in the calibration logs, "
        "times 1 + margin; tail: where the statistic is expected to cross once in 100 h of "
        "logs (a model of its tail and of how extremes grow with duration), times 1 + margin; "
        "extremes: observed extremes pushed out by the margin (the paper's inspection); "
        "quantile: the --quantile quantiles pushed out by the margin. Bounds are symmetric.",
    )
    margin: float = setting(
        2.0,
        scope=CALIBRATE,
        coerce=nonnegative_finite,
        metavar="FRACTION",
        what="a finite number >= 0",
        help="Room beyond what the calibration logs showed: for --method peak and tail a "
        "fraction of each bound, for extremes and quantile of the component's observed range.",
    )
    quantile: float | None = setting(
        None,
        scope=CALIBRATE,
        coerce=_quantile,
        metavar="Q",
        what="a number between 0.5 and 1",
        help=f"Quantile for --method quantile ({DEFAULT_QUANTILE:g} when not given).",
    )
    encoder_resolution: float | None = setting(
        None,
        scope=CALIBRATE,
        coerce=_optional_positive,
        metavar="RAD",
        what="a positive number of rad",
        help="Encoder resolution at the joint; bounds are never tighter than what it makes "
        "unavoidable. Default: estimated from the logs.",
    )
    # where the logs run
    scheduler: str | None = setting(
        None,
        scope=CLUSTER,
        metavar="ADDRESS",
        env="TDOFDI_SCHEDULER",
        what="a scheduler address",
        help="Run each log as a task on the Dask cluster of this scheduler (tcp://host:8786; "
        "pip install 'tdofdi[dask]'): the workers read the logs from the paths given, so they "
        "must see the same files. Default: $TDOFDI_SCHEDULER, else the logs run here.",
    )
    # condition monitoring
    history: str | None = setting(
        None,
        scope=HISTORY,
        path=True,
        metavar="FILE",
        what="a path",
        help="History database (SQLite, created when missing): detect adds every reported "
        "log's condition figures per joint to it (tdofdi_cli/history.py has the schema); "
        "tdofdi trend reads it.",
    )
    cell: str = setting(
        "default",
        scope=HISTORY,
        metavar="NAME",
        help="The robot or cell the logs come from: a history holds many, each trended on its own.",
    )
    trend_days: float = setting(
        14.0,
        scope=TREND,
        coerce=positive_finite,
        metavar="DAYS",
        what="a positive number of days",
        help="The recent window whose slope a trend is (the baseline is the history's first "
        "window).",
    )
    trend_limit: float = setting(
        1.5,
        scope=TREND,
        coerce=positive_finite,
        metavar="FACTOR",
        what="a positive number",
        help="A figure's limit: its baseline times this factor (peak_over_bound: 1, its "
        "bound); trend says when a rising figure will reach it.",
    )
    # files (settings file only; the commands have -o / --thresholds for them)
    thresholds: str | None = setting(
        None, scope=FILE, path=True, what="a path", help="The thresholds file."
    )
    calibration_logs: tuple[str, ...] = setting(
        (),
        scope=FILE,
        coerce=_globs,
        what="a list of paths or globs",
        help="Fault-free logs (globs) that tdofdi calibrate reads when given no LOG.",
    )
    # where the settings came from (not settings)
    config_path: str | None = field(default=None, metadata={})
    # the settings the user set, in the settings file or on the command line (not defaults)
    given: frozenset[str] = field(default=frozenset(), compare=False, metadata={})

    def calibration_paths(self) -> list[str]:
        """The calibration globs expanded, in sorted order per glob."""
        out: list[str] = []
        for pattern in self.calibration_logs:
            matches = sorted(glob.glob(pattern))
            out.extend(matches if matches else [pattern])
        return out


def specs() -> dict[str, Spec]:
    """Every setting's declaration, by name, in table order."""
    return {f.name: f.metadata["spec"] for f in fields(Settings) if "spec" in f.metadata}


def _field(name: str) -> Field[Any]:
    for f in fields(Settings):
        if f.name == name and "spec" in f.metadata:
            return f
    raise KeyError(name)


def default(name: str) -> Any:
    """The default of setting ``name`` (the one place it is declared)."""
    f = _field(name)
    assert f.default is not MISSING
    return f.default


def check(name: str, value: Any) -> Any:
    """``value`` checked and normalised as setting ``name``; BadOptions naming the option."""
    spec = specs()[name]
    try:
        return spec.coerce(value)
    except ValueError as err:
        raise BadOptions(f"{option_name(name)}: {err}") from None


def option_name(name: str) -> str:
    """The command-line spelling of setting ``name``."""
    return "--" + name.replace("_", "-")


# -- the settings file -----------------------------------------------------------------------
def find_config(start: str | Path | None = None) -> Path | None:
    """The ``tdofdi.toml`` of ``start`` (default: the working directory) or of its nearest
    parent that has one, up to the filesystem root; None when there is none."""
    folder = Path(start if start is not None else os.getcwd()).absolute()
    for candidate in (folder, *folder.parents):
        path = candidate / DEFAULT_CONFIG
        # anything but a folder by that name is the settings file, read or refused by what
        # it is (a FIFO, a device, a dangling link): never passed over in silence
        if os.path.lexists(path) and not path.is_dir():
            return path
    return None


def _load_toml(path: Path) -> dict[str, Any]:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    from tdofdi_cli.files import read_small

    raw = read_small(path, "settings file", BadSettings)
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise BadSettings(f"settings file {path} is not UTF-8 text ({err.reason})") from err
    except tomllib.TOMLDecodeError as err:
        raise BadSettings(f"settings file {path} is not valid TOML: {err}") from err
    except RecursionError:
        raise BadSettings(f"settings file {path} is not valid TOML: nested too deep") from None
    except ValueError:  # an integer of thousands of digits
        raise BadSettings(
            f"settings file {path} is not valid TOML: a number too long to read"
        ) from None


def file_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """The tables of a settings file (``[detect]`` ...): command name -> raw values."""
    raw = _load_toml(Path(path))
    return {k: v for k, v in raw.items() if isinstance(v, dict)}


def read_settings_file(path: str | Path) -> dict[str, Any]:
    """Parse a settings file's top-level keys into checked values; paths made relative to its
    folder. Tables (command sections) are left to :func:`file_sections`."""
    path = Path(path)
    raw = {k: v for k, v in _load_toml(path).items() if not isinstance(v, dict)}
    if "robot" in raw and "urdf" in raw:
        raise BadSettings(f"settings keys 'robot' and 'urdf' in {path}: give one of them")
    table = specs()
    out: dict[str, Any] = {}
    base = path.parent
    for key, value in raw.items():
        spec = table.get(key)
        if spec is None:
            raise BadSettings(
                f"unknown settings key {key!r} in {path}; known keys: {', '.join(table)}"
            )
        try:
            val = spec.coerce(value)
        except ValueError as err:
            raise BadSettings(
                f"settings key {key!r} in {path} {_reason(err, spec, value)}"
            ) from None
        if spec.path and val is not None and not Path(val).is_absolute():
            val = str(base / val)
        if key == "calibration_logs":
            val = tuple(v if Path(v).is_absolute() else str(base / v) for v in val)
        out[key] = val
    return out


def _reason(err: ValueError, spec: Spec, value: Any) -> str:
    text = str(err)
    if text.startswith("must "):
        return f"must be {spec.what}, not {value!r}"
    return f"must be {spec.what}: {text}"


def resolve_settings(given: dict[str, Any], config: str | None) -> Settings:
    """Defaults, then the settings file (``config``, else :func:`find_config`), then
    ``given``.

    ``given`` holds only the options the user typed (None values are ignored), already
    checked (the options' callbacks call the same ``coerce``).
    """
    settings = Settings()
    path = settings_path(config)
    from_file: dict[str, Any] = {}
    if path is not None:
        from_file = read_settings_file(path)
        settings = replace(settings, config_path=str(path), **from_file)
    known = specs()
    overrides = {k: v for k, v in given.items() if v is not None and k in known}
    typed = frozenset(from_file) | frozenset(overrides)
    if "robot" in overrides and "urdf" not in overrides:
        overrides["urdf"] = None
    if "urdf" in overrides and "robot" not in overrides:
        overrides["robot"] = None
    return replace(settings, given=typed, **overrides)


def settings_path(config: str | None) -> Path | None:
    """The settings file a command uses: ``config`` (which must exist), else the nearest
    ``tdofdi.toml`` (:func:`find_config`), else None. Said at -v (logging, info)."""
    if config is not None:
        from tdofdi_cli.files import check_file

        check_file(config, "settings file", BadSettings)
        log.info("settings from %s (--config)", config)
        return Path(config)
    found = find_config()
    if found is None:
        log.debug("no %s in %s or its parents", DEFAULT_CONFIG, os.getcwd())
    else:
        log.info("settings from %s", found)
    return found
