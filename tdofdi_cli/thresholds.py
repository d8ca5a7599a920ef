"""Residual thresholds: calibration from fault-free runs, the thresholds file, matching.

The paper (section IV) sets "upper and lower threshold bounds" per residual component by
inspecting the residuals of fault-free runs under various operating conditions. tdofdi does
the same, mechanically:

- ``peak`` (the settings table's default ``method``): the largest magnitude each statistic
  reached in the calibration logs, times 1 + ``margin``, the same on both sides. Host
  recorders' logs at other rates and on other motions than the calibration logs' hold the
  statistics to what was seen, not to a tail extrapolated from a few runs at one rate
  (``benchmarks/host_logs.py``).
- ``tail``: each bound is where the statistic is expected to cross once in 100 hours
  of logs at the calibration logs' rate (:mod:`tdofdi_cli.tails`: a peaks-over-threshold
  model of each statistic's tail, extrapolated with how extremes grow with duration, and
  never under the largest value seen), times 1 + ``margin``. Bounds set at the largest value
  a few runs showed are crossed by the next, longer run: on the real Panda log split in two
  files, calibration on the first half with ``extremes`` raised four false alarms on the
  second (``benchmarks/detection.py``). The
  false alarms per hour the model expects at the final bounds are recorded in the file
  (``statistics.expected_false_alarms_per_hour``) and reported by ``calibrate``.
- ``extremes`` (the paper's inspection): each bound is the observed extreme pushed out by
  ``margin`` times the observed range of that component.
- ``quantile``: the ``quantile`` and ``1 - quantile`` quantiles, pushed out by the margin.

Every method has a margin because the extreme of a few calibration runs underestimates the
extreme of the next run: on simulated unseen trajectories the healthy peaks of the torque
residual exceed the calibration peaks by up to 30 % (``benchmarks/detection.py``), and the
leave-one-out count in the file shows the user what is left of that risk.

No bound is tighter than the floor that encoder quantisation makes unavoidable: with
backward-difference velocities the position residual is the third difference of the
measured positions (r = Δη_d with η_d,q = Δ²q), so quantisation of step Δ alone produces up
to (1 + 3 + 3 + 1) Δ/2 = 4 Δ, and the torque residual T⁻¹ M̂ Δη_d,v up to 4 Δ M̂ / T²
(with logged velocities, 2 Δ and 2 Δ M̂/T² from the velocity path are not counted: the floor
is then 2 Δ on positions only). Δ is the encoder resolution: given, or estimated per joint as
the largest step of which every gap between distinct readings in the calibration logs is a
whole multiple (:func:`encoder_resolution`).

Calibration hygiene. With several logs, a leave-one-out check runs detection's own rule
(:func:`tdofdi_cli.channels.crossings`, :func:`~tdofdi_cli.channels.find_events`) on each log
against bounds from the others. A log that crosses them by more than :data:`OUTLIER` times
stands out from the others: likely a fault, not a new operating condition, and it is named
with the advice to drop it (raising the margin would hide that fault). Calibration also
records the envelope its logs covered (speeds, accelerations, torques per joint,
:mod:`tdofdi_cli.envelope`), against which detection warns.

A thresholds file carries the configuration that produced it; :func:`check_match` refuses
a log or an option set that differs.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tdofdi_cli import __version__
from tdofdi_cli.channels import (
    ANCHOR,
    GROUPS,
    channel_groups,
    crossings,
    filter_length,
    find_events,
    group_slice,
    held_lengths,
    layout,
    normalised,
    quiet_seconds,
    slow_lengths,
    statistic_names,
    statistics,
)
from tdofdi_cli.envelope import log_envelope, merge
from tdofdi_cli.errors import BadOptions, BadThresholds, ThresholdsMismatch
from tdofdi_cli.friction import FrictionFit
from tdofdi_cli.logs.types import JointLog
from tdofdi_cli.model import NominalModel, identified
from tdofdi_cli.momentum import MomentumConfig
from tdofdi_cli.observer import ObserverConfig, Residuals
from tdofdi_cli.settings import DEFAULT_QUANTILE, check, default
from tdofdi_cli.tails import TARGET_HOURS, expected_rate, tail_bounds
from tdofdi_cli.wallclock import plural

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
# A leave-one-out peak |ν| beyond this marks a calibration log as an outlier (likely faulty).
OUTLIER = 3.0


@dataclass
class Thresholds:
    """Lower and upper bounds per residual component (rad for r_pos, N m for r_tau)."""

    components: list[str]
    lower: np.ndarray
    upper: np.ndarray
    config: dict[str, Any]
    method: str = default("method")
    margin: float = default("margin")
    quantile: float | None = None
    floor: np.ndarray | None = None
    # Per component, the noisiest calibration log's spread (:func:`spread`): a log noisier
    # than that (another step, another recorder) gets its bounds widened in proportion.
    spread: np.ndarray | None = None
    statistics: dict[str, Any] = field(default_factory=dict)
    leave_one_out: list[dict[str, Any]] = field(default_factory=list)
    created: str = ""

    @property
    def joints(self) -> list[str]:
        return list(self.config["model"]["joints"])

    @property
    def sample_time(self) -> float:
        return float(self.config["sample_time"])

    @property
    def friction_fit(self) -> FrictionFit | None:
        """The joint friction calibration identified (``--friction fit``), or None."""
        data = self.config.get("observer", {}).get("friction_fit")
        if data is None:
            return None
        try:
            return FrictionFit.from_dict(data)
        except (KeyError, TypeError, ValueError) as err:
            raise BadThresholds(f"thresholds: damaged friction_fit ({err})") from err

    def step_range(self, c: int | None = None) -> tuple[float, float] | None:
        """The shortest and longest typical step (s) of the calibration logs, or of those
        that had a value of component ``c``; None when the thresholds record none."""
        steps = [
            float(x["log_step"])
            for x in self.statistics.get("logs", [])
            if x.get("log_step")
            and (c is None or (len(x.get("max") or []) > c and x["max"][c] is not None))
        ]
        return (min(steps), max(steps)) if steps else None

    def for_log(self, stats: np.ndarray, step: float) -> tuple[Thresholds, list[str]]:
        """These bounds for a log whose statistics are ``stats`` (its first rows: at most a
        block, the same in the whole-log and the block-wise path) and whose typical step is
        ``step`` (s), and what was changed, in words:

        - each position-channel bound times max(1, its spread in the log over the
          calibration's, :func:`spread`), so that a log whose step, timing or resolution
          make its readings noisier than every calibration log's is held to its own noise,
          not the calibration's (no sensor fault smaller than what the log's timing and
          resolution produce);
        - the filtered channel unwatched on a log whose step lies outside the steps of the
          calibration logs that had it (:data:`STEP_RANGE`): it compares e's means over
          windows of a few samples, whose healthy spread (e's noise from the readings'
          resolution and the instants, the model's error within a window) the step sets,
          and it is the one channel that only some timings have (the momentum observer's
          on a grid), so that one log at one rate may be all it was calibrated on."""
        th, notes = self._filtered_for(step)
        if th.spread is None or len(th.spread) != stats.shape[1]:
            return th, notes
        widened = th.widened(stats)
        return (widened[0], notes + widened[1]) if widened else (th, notes)

    def _filtered_for(self, step: float) -> tuple[Thresholds, list[str]]:
        cols = [i for i, c in enumerate(self.components) if c.startswith("f_tau.")]
        cols = [i for i in cols if self.watched(i)]
        if not cols:
            return self, []
        ranges = {i: self.step_range(i) for i in cols}
        off = [i for i, r in ranges.items() if r and not in_step_range(step, *r)]
        if not off:
            return self, []
        lower, upper = self.lower.copy(), self.upper.copy()
        lower[off], upper[off] = -UNMONITORED, UNMONITORED
        lo = min(r[0] for i, r in ranges.items() if i in off and r)
        hi = max(r[1] for i, r in ranges.items() if i in off and r)
        return replace(self, lower=lower, upper=upper), [
            f"the filtered torque channel is not watched: the calibration logs that had it "
            f"were at steps of {step_span(lo, hi)}, this log's are {step * 1e3:.4g} ms"
        ]

    def widened(self, stats: np.ndarray) -> tuple[Thresholds, list[str]] | None:
        """The position-channel bounds widened to the log's own spread (:meth:`for_log`),
        and what was widened, in words; None where nothing is."""
        assert self.spread is not None
        mine = spread(stats)
        # a calibrated spread under the quantisation floor's says nothing of the noise (a
        # quantised statistic that was mostly zero): the floor's share stands for it
        ref = np.maximum(self.spread, 0.25 * self.floor) if self.floor is not None else self.spread
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = np.where(ref > 0, mine / ref, 1.0)
        factor = np.where(np.isfinite(factor), np.maximum(factor, 1.0), 1.0)
        # the position channel and the held one only: their healthy spread is noise (the
        # instants' and the readings', which a step or a recorder sets; the torque readings'
        # on a joint held still, which a controller sets); the other torque channels' is the
        # model's error over the motion, and a fault that lasts moves it (it is no noise)
        noise = [c.startswith("r_pos.") for c in self.components]
        factor = np.where(noise, factor, 1.0)
        if not np.any(factor > 1.0):
            return None
        th = replace(self, lower=self.lower * factor, upper=self.upper * factor)
        wide = [(f, c) for f, c in zip(factor, self.components) if f >= WIDENED]
        if not wide:
            return th, []
        worst = max(wide)
        return th, [
            f"noisier than the calibration logs: bounds of {plural(len(wide), 'component')} "
            f"widened in proportion, up to x{worst[0]:.3g} ({worst[1]})"
        ]

    def watched(self, c: int) -> bool:
        """Whether component ``c`` is watched: a bound other than :data:`UNMONITORED` (a
        statistic no calibration log had a value of)."""
        return bool(self.upper[c] < UNMONITORED and self.lower[c] > -UNMONITORED)

    def normalised(self, values: np.ndarray) -> np.ndarray:
        """Residuals over their bound (:func:`tdofdi_cli.channels.normalised`)."""
        return normalised(values, self.lower, self.upper)

    def to_dict(self) -> dict[str, Any]:
        return {
            "tdofdi_thresholds": FORMAT_VERSION,
            "tool_version": __version__,
            "created": self.created,
            "config": self.config,
            "method": self.method,
            "margin": self.margin,
            "quantile": self.quantile,
            "components": self.components,
            "lower": [float(x) for x in self.lower],
            "upper": [float(x) for x in self.upper],
            "floor": None if self.floor is None else [float(x) for x in self.floor],
            "spread": None if self.spread is None else [float(x) for x in self.spread],
            "statistics": self.statistics,
            "leave_one_out": self.leave_one_out,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "thresholds") -> Thresholds:
        """Thresholds from a thresholds file's JSON object, every field checked first
        (:func:`check_fields`). How the bounds were made (``method``, ``margin``,
        ``quantile``) is shown, never used; a file that lacks one of them reads as the
        field's default here (what ``calibrate`` writes without options)."""
        check_fields(data, source)
        lower = np.asarray(data["lower"], dtype=float)
        upper = np.asarray(data["upper"], dtype=float)
        if np.any(lower >= 0) or np.any(upper <= 0):
            raise BadThresholds(f"{source} is damaged: bounds must straddle zero")
        floor = data.get("floor")
        spread_ = data.get("spread")
        made: dict[str, Any] = {k: data[k] for k in ("method", "quantile") if k in data}
        if "margin" in data:
            made["margin"] = float(data["margin"])
        return cls(
            components=list(data["components"]),
            lower=lower,
            upper=upper,
            config=data["config"],
            **made,
            floor=None if floor is None else np.asarray(floor, dtype=float),
            spread=None if spread_ is None else np.asarray(spread_, dtype=float),
            statistics=data.get("statistics", {}),
            leave_one_out=data.get("leave_one_out", []),
            created=data.get("created", ""),
        )


# -- the fields of a thresholds file: checked in one place --------------------------------------
# Friction coefficients beyond these are no joint's (N m s/rad, N m, rad/s): a larger one
# overflows the model's torques.
FRICTION_LIMIT = 1e6
FRICTION_VELOCITY_LIMIT = 1e3
FILTER_SAMPLES_LIMIT = 10**6  # a filter window of more samples is no detector's
COUNT_LIMIT = 10**15  # samples, alarms, logging steps: integers of no larger size


class _Fields:
    """The checks of one thresholds file; each failure is :class:`BadThresholds` naming the
    file, the field (``config.sample_time``) and what it must be."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, field_: str, must: str, value: Any) -> BadThresholds:
        text = json.dumps(value, default=str)
        if len(text) > 60:
            text = f"{text[:60]}... ({len(text)} characters)"
        return BadThresholds(
            f"{self.source} is not valid thresholds (damaged): {field_} must be {must}, not {text}"
        )

    def mapping(self, value: Any, field_: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(field_, "an object", value)
        return value

    def items(self, value: Any, field_: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(field_, "a list", value)
        return value

    def text(self, value: Any, field_: str, optional: bool = False) -> None:
        if not (isinstance(value, str) or (optional and value is None)):
            raise self.fail(field_, "a string" + (" or null" if optional else ""), value)

    def number(self, value: Any, field_: str, lo: float = -math.inf, hi: float = math.inf) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and not (math.isfinite(float(value)) and lo <= value <= hi):
            ok = False
        if not ok:
            span = "" if (lo, hi) == (-math.inf, math.inf) else f" from {lo:g} to {hi:g}"
            raise self.fail(field_, f"a finite number{span}", value)
        return float(value)

    def count(self, value: Any, field_: str, lo: int = 0, hi: int = COUNT_LIMIT) -> int:
        if not (isinstance(value, int) and not isinstance(value, bool) and lo <= value <= hi):
            raise self.fail(field_, f"an integer from {lo} to {hi:g}", value)
        return value

    def numbers(
        self,
        value: Any,
        field_: str,
        n: int | None = None,
        lo: float = -math.inf,
        hi: float = math.inf,
    ) -> None:
        items = self.items(value, field_)
        if n is not None and len(items) != n:
            raise self.fail(field_, f"a list of {n} numbers (one per component)", value)
        for i, x in enumerate(items):
            self.number(x, f"{field_}[{i}]", lo, hi)

    def setting(self, name: str, value: Any, field_: str) -> None:
        """A recorded setting, checked as the settings file's value would be."""
        from tdofdi_cli.settings import specs

        spec = specs()[name]
        try:
            spec.coerce(value)
        except ValueError:
            raise self.fail(field_, spec.what or "a valid value", value) from None


def check_fields(data: Any, source: str = "thresholds") -> None:
    """Refuse a thresholds file's JSON value unless every field tdofdi reads has its type and
    a sane range (a sample time from 1 µs to 60 s, friction coefficients a joint can have,
    bounds as finite numbers, one per component...): :class:`BadThresholds` naming the
    first field that does not."""
    if (
        not isinstance(data, dict)
        or isinstance(data.get("tdofdi_thresholds"), bool)
        or data.get("tdofdi_thresholds") != FORMAT_VERSION
    ):
        raise BadThresholds(f"{source} is not a tdofdi thresholds file (version 1)")
    f = _Fields(source)
    for key in ("components", "lower", "upper", "config"):
        if key not in data:
            raise BadThresholds(f"{source} is damaged: missing or bad {key!r}")
    comps = f.items(data["components"], "components")
    if not comps:
        raise f.fail("components", "a list of component names", comps)
    for i, c in enumerate(comps):
        f.text(c, f"components[{i}]")
    n = len(comps)
    for key in ("lower", "upper"):
        f.numbers(data[key], key, n)
    for key in ("floor", "spread"):
        if data.get(key) is not None:
            f.numbers(data[key], key, n, lo=0.0)
    if "method" in data:
        f.setting("method", data["method"], "method")
    if "margin" in data:
        f.setting("margin", data["margin"], "margin")
    if data.get("quantile") is not None:
        f.setting("quantile", data["quantile"], "quantile")
    for key in ("created", "tool_version"):
        if key in data:
            f.text(data[key], key)
    _check_config(f, f.mapping(data["config"], "config"))
    _check_statistics(f, data.get("statistics", {}))
    for i, entry in enumerate(f.items(data.get("leave_one_out", []), "leave_one_out")):
        entry = f.mapping(entry, f"leave_one_out[{i}]")
        if "alarms" in entry:
            f.count(entry["alarms"], f"leave_one_out[{i}].alarms")
        if "log" in entry:
            f.text(entry["log"], f"leave_one_out[{i}].log")


def _check_config(f: _Fields, config: dict[str, Any]) -> None:
    from tdofdi_cli.settings import SAMPLE_TIME_RANGE, specs

    for key in ("model", "sample_time", "observer"):
        if key not in config:
            raise BadThresholds(f"{f.source} is damaged: missing or bad 'config.{key}'")
    model = f.mapping(config["model"], "config.model")
    joints = f.items(model.get("joints"), "config.model.joints")
    if not joints:
        raise f.fail("config.model.joints", "a list of joint names", joints)
    for i, j in enumerate(joints):
        f.text(j, f"config.model.joints[{i}]")
    for key in ("name", "urdf", "hash"):
        if key in model:
            f.text(model[key], f"config.model.{key}", optional=True)
    f.number(config["sample_time"], "config.sample_time", *SAMPLE_TIME_RANGE)
    observer = f.mapping(config["observer"], "config.observer")
    known = specs()
    for key, value in observer.items():
        if key in known and value is not None:
            f.setting(key, value, f"config.observer.{key}")
    fit = observer.get("friction_fit")
    if fit is not None:
        fit = f.mapping(fit, "config.observer.friction_fit")
        where = "config.observer.friction_fit"
        for key in ("viscous", "coulomb"):
            f.numbers(fit.get(key), f"{where}.{key}", len(joints), 0.0, FRICTION_LIMIT)
        if "velocity" in fit:
            f.numbers(
                fit["velocity"], f"{where}.velocity", len(joints), 1e-9, FRICTION_VELOCITY_LIMIT
            )
        for key in ("rms_before", "rms_after"):
            if key in fit:
                f.numbers(fit[key], f"{where}.{key}", lo=0.0)
        if "identified" in fit:
            flags = f.items(fit["identified"], f"{where}.identified")
            if not all(isinstance(x, bool) for x in flags):
                raise f.fail(f"{where}.identified", "a list of true/false", flags)
    if "detector" in config:
        detector = f.mapping(config["detector"], "config.detector")
        if "filter_samples" in detector:
            f.count(
                detector["filter_samples"],
                "config.detector.filter_samples",
                1,
                FILTER_SAMPLES_LIMIT,
            )
    if config.get("logging") is not None:
        logging_ = f.mapping(config["logging"], "config.logging")
        if "steps" in logging_:
            for i, k in enumerate(f.items(logging_["steps"], "config.logging.steps")):
                f.count(k, f"config.logging.steps[{i}]", 1)
        if "log_step" in logging_:
            f.number(logging_["log_step"], "config.logging.log_step", *SAMPLE_TIME_RANGE)


def _check_statistics(f: _Fields, stats: Any) -> None:
    from tdofdi_cli.settings import SAMPLE_TIME_RANGE

    stats = f.mapping(stats, "statistics")
    if "samples" in stats:
        f.count(stats["samples"], "statistics.samples")
    for i, entry in enumerate(f.items(stats.get("logs", []), "statistics.logs")):
        entry = f.mapping(entry, f"statistics.logs[{i}]")
        where = f"statistics.logs[{i}]"
        if entry.get("samples") is not None:
            f.count(entry["samples"], f"{where}.samples")
        for key in ("sample_time", "log_step"):
            if entry.get(key) is not None:
                f.number(entry[key], f"{where}.{key}", *SAMPLE_TIME_RANGE)
    if stats.get("envelope") is not None:
        envelope = f.mapping(stats["envelope"], "statistics.envelope")
        for key, value in envelope.items():
            f.numbers(value, f"statistics.envelope.{key}", lo=0.0)
    if stats.get("expected_false_alarms_per_hour") is not None:
        f.number(
            stats["expected_false_alarms_per_hour"],
            "statistics.expected_false_alarms_per_hour",
            0.0,
        )


def load_thresholds(path: str) -> Thresholds:
    """The thresholds file ``path``, checked (:class:`BadThresholds` naming the cause)."""
    return Thresholds.from_dict(read_thresholds_json(path), source=path)


def read_thresholds_json(path: str) -> Any:
    """The JSON value of the file ``path`` (a regular file of bounded size,
    :func:`tdofdi_cli.files.read_small`), not yet checked to be thresholds."""
    from tdofdi_cli.files import read_small

    raw = read_small(path, "thresholds file", BadThresholds)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise BadThresholds(f"{path} is not a thresholds file (not UTF-8 text)") from err
    try:
        return json.loads(text)
    except json.JSONDecodeError as err:
        raise BadThresholds(f"{path} is not JSON ({err.msg} at line {err.lineno})") from err
    except RecursionError:
        raise BadThresholds(f"{path} is not a thresholds file (JSON nested too deep)") from None
    except ValueError:  # an integer of thousands of digits
        raise BadThresholds(
            f"{path} is not a thresholds file (a number too long to read)"
        ) from None


def configuration(
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    sample_time: float,
    filter_samples: int,
    logging: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """What must match between calibration and detection. ``sample_time`` is the controller
    period; ``logging`` the logging pattern calibrated on (``steps``: controller periods
    between logged samples, ``log_step``: their typical interval, s)."""
    out: dict[str, Any] = {
        "model": model.describe(),
        "sample_time": sample_time,
        # the method first, then its settings (files without it are td's)
        "observer": {"observer": config.observer, **config.describe()},
        "detector": {"filter_samples": filter_samples},
    }
    fit = model.identified_friction(config.friction)
    if fit is not None:
        out["observer"]["friction_fit"] = fit.to_dict()
    if logging is not None:
        out["logging"] = logging
    return out


def _logging(runs: list[CalibrationRun]) -> dict[str, Any]:
    """The logging pattern of calibration runs: controller periods between logged samples
    (the union of the logs' patterns) and the typical interval (median over the logs)."""
    steps: set[int] = set()
    for r in runs:
        steps.update(r.log.defects.get("logging", {}).get("steps", [1]))
    return {
        "steps": sorted(steps),
        "log_step": float(np.median([r.log.log_step for r in runs])),
    }


def check_match(
    th: Thresholds, model: NominalModel, config: ObserverConfig | MomentumConfig
) -> None:
    """Refuse a model, joint set or observer settings that differ from the calibration's.
    A log's step is no such setting: bounds are scaled to each log's own spread
    (:meth:`Thresholds.for_log`), and a step outside the calibrated ones is a warning."""
    want = th.config
    diffs: list[str] = []
    mine = model.describe()
    if list(want["model"]["joints"]) != list(mine["joints"]):
        diffs.append(
            f"joints {','.join(want['model']['joints'])} (thresholds) vs {','.join(mine['joints'])}"
        )
    elif want["model"].get("hash") != mine["hash"]:
        diffs.append(
            f"model {want['model'].get('name')} [{want['model'].get('hash')}] (thresholds) vs "
            f"{mine['name']} [{mine['hash']}]"
        )
    obs = config.describe()
    # One method per thresholds file; files from before the momentum method are td's.
    method = want["observer"].get("observer", "td")
    if method != config.observer:
        raise ThresholdsMismatch(
            f"thresholds do not match: observer {method} (thresholds) vs {config.observer}: "
            f"calibrate with --observer {config.observer}, or detect with --observer {method}"
        )
    for key, value in want["observer"].items():
        if key in obs and _norm(obs[key]) != _norm(value):
            diffs.append(f"{key} {_show(value)} (thresholds) vs {_show(obs[key])}")
    if identified(config.friction) and identified(want["observer"].get("friction")):
        fit = want["observer"].get("friction_fit")
        mine_fit = model.identified_friction(config.friction)
        if (fit is None) != (mine_fit is None):  # neither: no friction on either side
            diffs.append(
                "friction fit: no identified friction "
                + ("in the thresholds" if fit is None else "in the model")
            )
        elif fit is not None and mine_fit is not None:
            for key in ("viscous", "coulomb", "velocity"):
                if _norm(fit.get(key)) != _norm(getattr(mine_fit, key)):
                    diffs.append(
                        f"friction fit {key} {_show(fit.get(key))} (thresholds) vs "
                        f"{_show(getattr(mine_fit, key))}"
                    )
    if diffs:
        raise ThresholdsMismatch("thresholds do not match: " + "; ".join(diffs))


def _norm(v: Any) -> Any:
    return [float(x) for x in v] if isinstance(v, (list, tuple)) else v


def _show(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return ",".join(f"{x:g}" for x in v)
    if isinstance(v, bool):
        return "on" if v else "off"
    return str(v)


# -- calibration ---------------------------------------------------------------------------
def quantum(gaps: np.ndarray, most: int = 8, tolerance: float = 0.05) -> float:
    """The largest step Δ of which (nearly) every gap is a whole multiple: the smallest gap g
    divided by the smallest k <= ``most`` for which 99 % of the gaps are within
    ``tolerance`` Δ of a multiple of g / k; g when there is none (unquantised readings)."""
    g = float(gaps.min())
    for k in range(1, most + 1):
        r = gaps / (g / k)
        if np.mean(np.abs(r - np.round(r)) < tolerance) >= 0.99:
            return g / k
    return g


def encoder_resolution(logs: list[JointLog]) -> np.ndarray:
    """Per joint, the encoder (or logging) resolution Δ of the position readings in the logs
    (rad): the step every gap between distinct readings is a multiple of (:func:`quantum`).
    The smallest gap alone overestimates Δ when the joint never moved by a single count
    between two readings (4 µrad for a 1 µrad encoder on a joint always moving 4 counts or
    more per sample), which would loosen the quantisation floor."""
    n = len(logs[0].joints)
    res = np.full(n, np.inf)
    for j in range(n):
        # Distinct readings sorted: a quantised joint leaves gaps that are multiples of Δ.
        values = np.unique(np.concatenate([log.position[:, j] for log in logs]))
        d = np.diff(values)
        nz = d[d > 1e-15]
        if nz.size:
            res[j] = quantum(nz)
    # A joint that never moved gives no estimate: take the finest of the others (the logger's
    # resolution is usually common to all joints).
    known = np.isfinite(res)
    res[~known] = res[known].min() if known.any() else 0.0
    return res


def quantisation_floor(
    resolution: np.ndarray, inertia_max: np.ndarray, T: float, velocity: str, m: int
) -> np.ndarray:
    """The smallest honest bound per component [r_pos, r_tau, f_tau, s_tau], from the encoder
    resolution (see the module doc; f_tau and s_tau average the quantisation over m and over
    the slow channel's recent window)."""
    a = slow_lengths(T)[0]
    if velocity == "difference":
        tau = 4 * resolution * inertia_max / T**2
        return np.concatenate([4 * resolution, tau, tau / m, tau / a])
    zero = np.zeros_like(resolution)
    return np.concatenate([2 * resolution, zero, zero, zero])


# A joint held still for less than this in all the calibration logs together (s) gets no
# bound on the held channel (it is not watched): a few held samples are no calibration.
HELD_CALIBRATION = 1.0


def _held_columns(observer: str, groups: int, n: int) -> tuple[slice, slice] | None:
    """The columns of the slow channel and of the held one in the first ``groups``
    statistics of ``observer``'s layout, or None when the held one is not among them."""
    slow, still = group_slice(observer, "s_tau", n), group_slice(observer, "h_tau", n)
    if slow is None or still is None or still.stop > groups * n:
        return None
    return slow, still


def held_floor(floor: np.ndarray, groups: int, n: int, observer: str) -> np.ndarray:
    """The quantisation floor of every group: the held channel's is the slow channel's (the
    same values, where the joint is held)."""
    cols = _held_columns(observer, groups, n)
    if cols is not None and len(floor) == cols[1].start:
        return np.concatenate([floor, floor[cols[0]]])
    return floor


# The held channel's bound is at least this share of the slow channel's: at most this many
# times more sensitive than the motion's bound, whatever a few held seconds of calibration
# showed (a joint that hunts about its set point shows more on the next log than on them).
HELD_SHARE = 0.5


def held_share(
    lower: np.ndarray, upper: np.ndarray, groups: int, observer: str
) -> tuple[np.ndarray, np.ndarray]:
    """The bounds with the held channel's raised to :data:`HELD_SHARE` of the slow one's."""
    cols = _held_columns(observer, groups, len(upper) // groups)
    if cols is None:
        return lower, upper
    slow, still = cols
    upper, lower = upper.copy(), lower.copy()
    upper[still] = np.maximum(upper[still], HELD_SHARE * upper[slow])
    lower[still] = np.minimum(lower[still], HELD_SHARE * lower[slow])
    return lower, upper


def unheld(logs: list[np.ndarray], groups: int, step: float, observer: str) -> None:
    """The held channel's columns of the calibration statistics (``logs``, in place) emptied
    (NaN) for the joints held still for less than :data:`HELD_CALIBRATION` in them all."""
    cols = _held_columns(observer, groups, logs[0].shape[1] // groups) if logs else None
    if cols is None:
        return
    still = cols[1]
    held = sum(np.isfinite(x[:, still]).sum(axis=0) for x in logs)
    short = held * step < HELD_CALIBRATION
    for x in logs:
        x[:, still][:, short] = np.nan


def unfiltered(logs: list[np.ndarray], groups: int) -> None:
    """The filtered channel's columns of the calibration statistics (``logs``, in place)
    emptied (NaN) unless every calibration log has values of them: the momentum observer
    computes it on a grid only, and its bound from some of the logs (one rate, one motion)
    holds for those alone (:meth:`Thresholds.for_log` leaves it to the steps it had)."""
    cols = group_slice("momentum", "f_tau", logs[0].shape[1] // groups) if logs else None
    if cols is None or groups <= layout("momentum").index("f_tau"):
        return
    if any(not np.isfinite(x[:, cols]).any() for x in logs):
        for x in logs:
            x[:, cols] = np.nan


def declustering_gaps(
    n: int, T: float, episode: int | None = None, observer: str = "td"
) -> np.ndarray:
    """Per component of the method's statistics, the samples within which exceedances of a
    statistic's tail are one episode: the observer's few samples for r (``episode`` for a
    residual with a longer memory: the momentum observer's), each window's length for the
    channels."""
    a, b = slow_lengths(T)
    m = filter_length(T)
    c, d = held_lengths(T)
    r_tau = 3 if episode is None else episode
    gap = {"r_pos": 3, "r_tau": r_tau, "f_tau": 2 * m, "s_tau": a + b, "h_tau": c + d}
    return np.concatenate([np.full(n, gap[g]) for g in layout(observer)])


def quantile_used(quantile: float | None) -> float:
    """The quantile ``--method quantile`` bounds at: ``quantile``, or the default when None."""
    return DEFAULT_QUANTILE if quantile is None else quantile


def bounds(
    logs: list[np.ndarray],
    method: str,
    margin: float,
    quantile: float | None,
    floor: np.ndarray,
    sample_time: float,
    groups: int = len(GROUPS),
    episode: int | None = None,
    observer: str = "td",
) -> tuple[np.ndarray, np.ndarray, list[Any] | None]:
    """Lower and upper bounds per column of the healthy statistics (``logs``: one array per
    calibration log, rows with a NaN left out; the first ``groups`` statistics), and for
    ``tail`` the fitted tails (``episode``: :func:`declustering_gaps`). A column no log has
    a value in (a channel the logs' time base cannot give: the momentum observer's filtered
    one on host stamps) gets ±:data:`UNMONITORED`: it is not watched."""
    seen = np.any([np.isfinite(x).any(axis=0) for x in logs], axis=0)
    if not seen.all():
        logs = [np.where(seen, x, 0.0) for x in logs]
        lower, upper, fits = bounds(
            logs,
            method,
            margin,
            quantile,
            np.where(seen, floor, 0.0),
            sample_time,
            groups,
            episode,
            observer,
        )
        return np.where(seen, lower, -UNMONITORED), np.where(seen, upper, UNMONITORED), fits
    fits = None
    if method == "tail":
        C = logs[0].shape[1]
        gaps = declustering_gaps(C // groups, sample_time, episode, observer)[:C]
        lo, hi, fits = tail_bounds(logs, sample_time, gaps)
        # never under what a fault-free log showed (a lone spike beyond the fitted tail)
        seen = np.vstack(logs)
        lo = np.minimum(lo, np.nanmin(seen, axis=0))
        hi = np.maximum(hi, np.nanmax(seen, axis=0))
        lower = np.minimum((1 + margin) * lo, 0.0)
        upper = np.maximum((1 + margin) * hi, 0.0)
        return (*_floored(lower, upper, floor), fits)
    stacked = np.vstack(logs)
    if method == "peak":  # the largest magnitude seen, times 1 + margin
        top = (1 + margin) * np.nanmax(np.abs(stacked), axis=0)
        return (*_floored(-top, top, floor), fits)
    if method == "extremes":
        lo, hi = np.nanmin(stacked, axis=0), np.nanmax(stacked, axis=0)
    elif method == "quantile":
        q = quantile_used(quantile)
        lo, hi = np.nanquantile(stacked, 1 - q, axis=0), np.nanquantile(stacked, q, axis=0)
    else:
        raise BadOptions(f"unknown calibration method {method!r} (tail, extremes or quantile)")
    span = hi - lo
    lower = np.minimum(lo - margin * span, 0.0)
    upper = np.maximum(hi + margin * span, 0.0)
    return (*_floored(lower, upper, floor), fits)


def _floored(
    lower: np.ndarray, upper: np.ndarray, floor: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric, never tighter than quantisation allows, and never zero (a bound must
    straddle zero). Symmetric: the side a few calibration logs left quiet is a guess (a
    model error whose sign depends on the configuration, which another motion turns over:
    on the real Panda log cut in pieces, a joint whose residual was negative in every
    calibration piece was positive in the next one at ten times its positive bound)."""
    tiny = np.finfo(float).tiny
    side = np.maximum(np.maximum(-lower, upper), np.maximum(floor, tiny))
    return -side, side.copy()


# The bound of a statistic that no calibration log had a value of: never crossed (finite, so
# that the thresholds file stays JSON).
UNMONITORED = float(np.finfo(float).max)

# A log's typical step this far beyond the calibration logs' (a factor either way) is
# outside the calibrated range.
STEP_RANGE = 1.25


def in_step_range(step: float, lo: float, hi: float) -> bool:
    """Whether a typical ``step`` lies within the calibrated ``lo``-``hi`` (:data:`STEP_RANGE`)."""
    return lo / STEP_RANGE <= step <= hi * STEP_RANGE


def step_span(lo: float, hi: float) -> str:
    """Calibrated steps in words: "2 ms" or "2-4.5 ms"."""
    return (
        f"{lo * 1e3:.4g} ms" if f"{lo:.4g}" == f"{hi:.4g}" else f"{lo * 1e3:.4g}-{hi * 1e3:.4g} ms"
    )


# A component's bounds widened this many times or more are named in the log's warning.
WIDENED = 1.5
# Rows of a log's statistics its spread is taken on: the first anchor chunk (the whole-log
# and the block-wise paths see the same rows; a block is at least that long).
SPREAD_ROWS = ANCHOR


def spread(stats: np.ndarray, rows: int = SPREAD_ROWS) -> np.ndarray:
    """Per column, the noise of a log's statistics over its first ``rows`` rows: 1.4826 times
    the median absolute deviation from the median (the standard deviation of Gaussian
    noise; a sensor fault's few rows move it little), NaN skipped; 0 for a column without
    values."""
    x = stats[:rows]
    out = np.zeros(x.shape[1])
    for c in range(x.shape[1]):
        v = x[:, c]
        v = v[np.isfinite(v)]
        if v.size:
            out[c] = 1.4826 * float(np.median(np.abs(v - np.median(v))))
    return out


@dataclass
class CalibrationRun:
    path: str
    log: JointLog
    residuals: Residuals
    inertia_max: np.ndarray  # per joint, max of the diagonal of M̂ over the log
    envelope: dict[str, list[float]] = field(default_factory=dict)  # envelope.envelope(log)


def calibrate(
    runs: list[CalibrationRun],
    model: NominalModel,
    config: ObserverConfig | MomentumConfig,
    method: str = default("method"),
    margin: float = default("margin"),
    quantile: float | None = default("quantile"),
    resolution: np.ndarray | None = None,
) -> Thresholds:
    """Thresholds from fault-free runs, with leave-one-out false-alarm counts."""
    if not runs:
        raise BadOptions("calibrate needs at least one fault-free log")
    method = check("method", method)
    margin = check("margin", margin)
    quantile = check("quantile", quantile)
    # Logs of one robot at any rates and step patterns calibrate together: every window is a
    # duration, and each statistic's healthy spread is scaled to each log's step at detection.
    for run in runs[1:]:
        if run.log.joints != runs[0].log.joints:
            raise BadOptions(f"logs disagree on joints: {runs[0].path} vs {run.path}")
    T = float(np.median([r.log.sample_time for r in runs]))
    # The quantisation floor grows as the step shrinks: the shortest typical step rules.
    T_log = float(min(r.log.log_step for r in runs))
    m = filter_length(T_log)
    res_per_log = []
    full_stats = []
    for r in runs:
        st = statistics(r.residuals)
        full_stats.append(st)
        # rows with a residual; the channels' first rows (their windows' warm-up) are NaN
        n2 = r.residuals.values.shape[1]
        res_per_log.append(st[np.isfinite(st[:, :n2]).all(axis=1)])
    empty = [r.path for r, v in zip(runs, res_per_log) if len(v) == 0]
    if empty:
        raise BadOptions(f"no residual samples in {', '.join(empty)} (too short?)")
    if resolution is None:
        resolution = encoder_resolution([r.log for r in runs])
    inertia_max = np.max([r.inertia_max for r in runs], axis=0)
    groups = channel_groups(runs[0].residuals)
    if isinstance(config, MomentumConfig):
        floor = config.quantisation_floor(resolution, inertia_max, T_log, m, slow_lengths(T_log)[0])
    else:
        floor = quantisation_floor(resolution, inertia_max, T_log, config.velocity, m)
    floor = held_floor(floor, groups, len(runs[0].log.joints), config.observer)
    unheld(res_per_log, groups, T_log, config.observer)
    if config.observer == "momentum":
        unfiltered(res_per_log, groups)
    episode = config.episode(T_log) if isinstance(config, MomentumConfig) else None
    lower, upper, fits = bounds(
        res_per_log, method, margin, quantile, floor, T_log, groups, episode, config.observer
    )
    lower, upper = held_share(lower, upper, groups, config.observer)

    names = statistic_names(runs[0].residuals.joints, groups, config.observer)
    th = Thresholds(
        components=names,
        lower=lower,
        upper=upper,
        config=configuration(model, config, T, m, _logging(runs)),
        method=method,
        margin=margin,
        quantile=quantile_used(quantile) if method == "quantile" else None,
        floor=floor,
        spread=np.max([spread(st) for st in full_stats], axis=0),
        created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    )
    still = [
        j
        for i, j in enumerate(runs[0].log.joints)
        if all(np.ptp(r.log.position[:, i]) == 0 for r in runs)
    ]
    samples = sum(len(v) for v in res_per_log)
    th.statistics = {
        "samples": samples,
        "hours": samples * T_log / 3600.0,
        "still_joints": still,
        "encoder_resolution": [float(x) for x in resolution],
        "envelope": merge([r.envelope or log_envelope(r.log) for r in runs]),
        "logs": [
            {
                "log": r.path,
                "samples": int(len(v)),
                "sample_time": r.log.sample_time,
                "log_step": r.log.log_step,
                "min": _finite(v, np.nanmin),
                "max": _finite(v, np.nanmax),
                "std": _finite(v, np.nanstd),
                "warnings": list(r.log.warnings),
            }
            for r, v in zip(runs, res_per_log)
        ],
    }
    if fits is not None:
        th.statistics["false_alarm_target_hours"] = TARGET_HOURS
        th.statistics["expected_false_alarms_per_hour"] = expected_rate(fits, lower, upper)
        th.statistics["tails"] = [
            {"component": c, "lower": lo.to_dict(), "upper": hi.to_dict()}
            for c, (lo, hi) in zip(names, fits)
        ]
    # Leave-one-out: thresholds from the other logs, alarms they would raise on this one,
    # by detection's own rule (channels.crossings, channels.find_events).
    if len(runs) > 1:
        for i, run in enumerate(runs):
            others = [v for j, v in enumerate(res_per_log) if j != i]
            lo_i, hi_i, _ = bounds(
                others, method, margin, quantile, floor, T_log, groups, episode, config.observer
            )
            over, peak = crossings(full_stats[i], lo_i, hi_i)
            alarm = np.asarray(over.any(axis=1))
            events = find_events(alarm, run.log.time, quiet_seconds(run.log.log_step))
            worst = float(peak.max()) if peak.size else 0.0
            entry: dict[str, Any] = {
                "log": run.path,
                "alarms": len(events),
                "samples_over": int(alarm.sum()),
                "peak_over_threshold": worst if math.isfinite(worst) else None,
                "outlier": bool(math.isfinite(worst) and worst > OUTLIER),
            }
            if entry["outlier"]:
                entry["stands_out"] = [names[c] for c in np.flatnonzero(peak > OUTLIER)]
            th.leave_one_out.append(entry)
    return th


def _finite(v: np.ndarray, how: Any) -> list[float | None]:
    """``how`` (a NaN-skipping reduction) of each column, None for a column without values."""
    out: list[float | None] = []
    for c in range(v.shape[1]):
        col = v[:, c]
        col = col[np.isfinite(col)]
        out.append(float(how(col)) if col.size else None)
    return out


def save_thresholds(th: Thresholds) -> str:
    return json.dumps(th.to_dict(), indent=2) + "\n"
