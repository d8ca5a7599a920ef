"""Settings: the command line over the settings file over the defaults.

A settings file (``tdofdi.toml`` in the working directory, or ``--config FILE``) holds the
same settings as the shared command-line options, plus the calibration logs (globs) and the
thresholds path::

    robot = "puma560"            # or: urdf = "robot.urdf"
    joints = ["joint1", "joint2"]
    dynamics = "gravity"
    inertia = "diagonal"
    k1 = 1.0                     # or one per joint: [1.0, 0.8, ...]
    k2 = 1.0
    delay_compensation = true
    velocity = "difference"
    sample_time = 0.001
    position_topic = "/joint_states"
    torque_topic = "/effort_controller/commands"
    time_source = "header"
    torque_pairing = "next"
    columns = "time=stamp,pos=q{n},tau=u{n}"   # CSV column mapping, as --columns
    thresholds = "thresholds.json"
    calibration_logs = ["runs/healthy/*.mcap"]

Relative paths in the file are relative to the file's folder. Options given on the command
line override the file. An unknown key, a wrong type or a value out of the option's choices
is a :class:`BadSettings` that names the key.
"""

from __future__ import annotations

import glob
import sys
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from tdofdi_cli.errors import BadSettings

DEFAULT_CONFIG = "tdofdi.toml"


@dataclass(frozen=True)
class Settings:
    robot: str | None = None
    urdf: str | None = None
    joints: tuple[str, ...] | None = None
    dynamics: str = "gravity"
    inertia: str = "diagonal"
    k1: tuple[float, ...] = (1.0,)
    k2: tuple[float, ...] = (1.0,)
    delay_compensation: bool = True
    velocity: str = "difference"
    sample_time: float | None = None
    position_topic: str | None = None
    torque_topic: str | None = None
    time_source: str = "header"
    torque_pairing: str = "next"
    columns: str | None = None  # CSV column mapping (tdofdi_cli.logs.csvlog)
    implementation: str = "batch"
    thresholds: str | None = None
    calibration_logs: tuple[str, ...] = field(default_factory=tuple)
    config_path: str | None = None

    # -- what the core needs ----------------------------------------------------------------
    def observer_config(self):
        from tdofdi_cli.observer import ObserverConfig

        return ObserverConfig(
            dynamics=self.dynamics,  # type: ignore[arg-type]
            inertia=self.inertia,  # type: ignore[arg-type]
            k1=tuple(self.k1),
            k2=tuple(self.k2),
            delay_compensation=self.delay_compensation,
            velocity=self.velocity,  # type: ignore[arg-type]
        )

    def load_model(self):
        from tdofdi_cli.model import NominalModel

        return NominalModel.load(robot=self.robot, urdf=self.urdf, joints=self.joints)

    def calibration_paths(self) -> list[str]:
        """The calibration globs expanded, in sorted order per glob."""
        out: list[str] = []
        for pattern in self.calibration_logs:
            matches = sorted(glob.glob(pattern))
            out.extend(matches if matches else [pattern])
        return out


# key -> (accepted python types, description for messages)
_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "robot": ((str,), "a string"),
    "urdf": ((str,), "a string"),
    "joints": ((list, str), "a list of joint names"),
    "dynamics": ((str,), "one of gravity, full, none"),
    "inertia": ((str,), "one of diagonal, full"),
    "k1": ((float, int, list), "a number or a list of numbers"),
    "k2": ((float, int, list), "a number or a list of numbers"),
    "delay_compensation": ((bool,), "true or false"),
    "velocity": ((str,), "one of difference, logged"),
    "sample_time": ((float, int), "a number of seconds"),
    "position_topic": ((str,), "a string"),
    "torque_topic": ((str,), "a string"),
    "time_source": ((str,), "one of header, log"),
    "torque_pairing": ((str,), "one of next, previous"),
    "columns": ((str,), "a CSV column mapping such as 'time=stamp,pos=q{n},tau=u{n}'"),
    "implementation": ((str,), "one of batch, reference"),
    "thresholds": ((str,), "a path"),
    "calibration_logs": ((list, str), "a list of paths or globs"),
}
_PATH_KEYS = ("urdf", "thresholds")
# Keys that take one of a few words (the choices of the matching command-line option).
_CHOICES: dict[str, tuple[str, ...]] = {
    "dynamics": ("gravity", "full", "none"),
    "inertia": ("diagonal", "full"),
    "velocity": ("difference", "logged"),
    "time_source": ("header", "log"),
    "torque_pairing": ("next", "previous"),
    "implementation": ("batch", "reference"),
}


def _coerce(key: str, value: Any) -> Any:
    types, what = _TYPES[key]
    if isinstance(value, bool) and bool not in types:
        raise BadSettings(f"settings key {key!r} must be {what}, not {value!r}")
    if not isinstance(value, types):
        raise BadSettings(f"settings key {key!r} must be {what}, not {value!r}")
    if key in _CHOICES and value not in _CHOICES[key]:
        raise BadSettings(f"settings key {key!r} must be {what}, not {value!r}")
    if key in ("k1", "k2"):
        vals = value if isinstance(value, list) else [value]
        if not vals or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals
        ):
            raise BadSettings(f"settings key {key!r} must be {what}, not {value!r}")
        if not all(0.0 < v < 2.0 for v in vals):
            raise BadSettings(f"settings key {key!r}: observer gains need 0 < k < 2, not {value!r}")
        return tuple(float(v) for v in vals)
    if key in ("joints", "calibration_logs"):
        vals = value
        if isinstance(value, str):  # joints = "a,b" as on the command line; one glob
            vals = (
                [v.strip() for v in value.split(",") if v.strip()] if key == "joints" else [value]
            )
        if not all(isinstance(v, str) for v in vals):
            raise BadSettings(f"settings key {key!r} must be {what}, not {value!r}")
        return tuple(vals)
    if key == "sample_time":
        if value <= 0:
            raise BadSettings(f"settings key 'sample_time' must be positive, not {value!r}")
        return float(value)
    return value


def read_settings_file(path: str | Path) -> dict[str, Any]:
    """Parse a settings file into checked values; paths made relative to its folder."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise BadSettings(f"cannot read settings file {path}: {err.strerror or err}") from err
    except tomllib.TOMLDecodeError as err:
        raise BadSettings(f"settings file {path} is not valid TOML: {err}") from err
    if "robot" in raw and "urdf" in raw:
        raise BadSettings(f"settings keys 'robot' and 'urdf' in {path}: give one of them")
    out: dict[str, Any] = {}
    base = path.parent
    for key, value in raw.items():
        if key not in _TYPES:
            raise BadSettings(
                f"unknown settings key {key!r} in {path}; known keys: {', '.join(_TYPES)}"
            )
        val = _coerce(key, value)
        if key in _PATH_KEYS and not Path(val).is_absolute():
            val = str(base / val)
        if key == "calibration_logs":
            val = tuple(v if Path(v).is_absolute() else str(base / v) for v in val)
        out[key] = val
    return out


def resolve_settings(given: dict[str, Any], config: str | None) -> Settings:
    """Defaults, then the settings file (``config`` or ./tdofdi.toml), then ``given``.

    ``given`` holds only the options the user typed (None values are ignored).
    """
    settings = Settings()
    path = config
    if path is None and Path(DEFAULT_CONFIG).is_file():
        path = DEFAULT_CONFIG
    if path is not None:
        if not Path(path).is_file():
            raise BadSettings(f"settings file {path} does not exist")
        settings = replace(settings, config_path=str(path), **read_settings_file(path))
    known = {f.name for f in fields(Settings)}
    overrides = {k: v for k, v in given.items() if v is not None and k in known}
    if "robot" in overrides and "urdf" not in overrides:
        overrides["urdf"] = None
    if "urdf" in overrides and "robot" not in overrides:
        overrides["robot"] = None
    return replace(settings, **overrides)
