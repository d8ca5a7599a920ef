"""The faults and alarms of a detection report, made actionable: mode and figures, ends,
consequences, wall-clock times.

Detection (:func:`tdofdi_cli.detect.detect`) finds events and isolates each (joint, class,
onset); a later event of the same joint and class is listed as an alarm "caused by" that
joint. :func:`annotate` then, on the report:

- pairs each fault with the first later event of its joint and class that undoes it
  (:func:`tdofdi_cli.modes.undoes`): that is the fault's end (``end_offset``, ``end_time``,
  ``end_iso``), not an alarm; such an event that does not undo the fault (the same fault
  growing, or coming back after its end) is a fault of its own; where the mode finds the
  end inside the fault's own event (a short pulse), an event of that joint starting there
  (within the quiet time) is the end's step back, not a fault; with the momentum observer,
  an actuator fault whose residual was back at its level before the onset (within a
  quarter of its size, for the quiet time, :func:`level_end`) well before the later event
  taken for its end ended there, and that event (the next collision on the joint) is a
  fault of its own;
- makes an actuator event of a joint whose sensor fault has not ended by then an alarm
  caused by that sensor fault: the observer evaluates the model at the wrong reading for as
  long as the fault lasts (a drifting reading takes the arm's gravity torque with it, a
  ramp in the torque residual), and no torque residual of that joint can be trusted then;
- gives every fault its ``mode`` and the figures the mode needs (:mod:`tdofdi_cli.modes`),
  read up to the fault's end;
- marks every alarm as a consequence: ``type`` is ``"consequence"`` (a script that selects
  ``type == "sensor"`` never mistakes an alarm for a sensor fault), ``cause_type`` the class
  of the fault that caused it, ``caused_by`` its joint;
- adds ``onset_iso`` (and ``end_iso``) when the log's time is absolute
  (:func:`tdofdi_cli.wallclock.is_absolute`);
- rounds the estimated figures to :data:`DIGITS` significant digits (they are estimates:
  more digits would only be noise).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.wallclock import is_absolute, iso_sample

if TYPE_CHECKING:  # for the annotations only
    from tdofdi_cli.logs.types import JointLog
    from tdofdi_cli.model import NominalModel
    from tdofdi_cli.observer import Residuals

# Significant digits of the estimated figures in the machine-readable reports.
DIGITS = 4
FIGURES = ("size", "rate", "ratio", "rise_time")


def significant(x: float, digits: int = DIGITS) -> float:
    """``x`` rounded to ``digits`` significant digits."""
    if not math.isfinite(x) or x == 0:
        return x
    return round(x, digits - 1 - int(math.floor(math.log10(abs(x)))))


def annotate(
    report: dict[str, Any],
    log: JointLog,
    res: Residuals,
    model: NominalModel,
    inertia: str,
    between: Callable[[], None] | None = None,
) -> dict[str, Any]:
    """``report`` (as :func:`tdofdi_cli.detect.detect` makes it) with modes, ends,
    consequences and wall-clock times (see the module docstring); changed in place.
    ``between``: called after each fault's mode (:func:`tdofdi_cli.detect.report_events`)."""
    from tdofdi_cli.channels import quiet_seconds
    from tdofdi_cli.modes import classify

    joints = list(res.joints)
    quiet = quiet_seconds(res.step)
    faults, alarms = _ends(report["faults"], report["alarms"], quiet)
    found: list[tuple[str, float]] = []  # (joint, end) of the faults whose mode saw them end
    kept = []
    pending = sorted(faults, key=lambda f: f["onset_offset"])
    while pending:
        f = pending.pop(0)
        ended_by = f.pop("_ended_by", None)
        if any(f["joint"] == jn and abs(f["onset_offset"] - end) <= quiet for jn, end in found):
            continue  # the step back of a fault that ended there: its end, no fault of its own
        kept.append(f)
        j = joints.index(f["joint"])
        k0 = _sample(res, f["onset_offset"])
        stop = _sample(res, f["end_offset"]) if "end_offset" in f else None
        mode = classify(log, res, model, inertia, j, f["type"], k0, stop, fallback=f["size"])
        f.pop("rate", None)  # isolation's first-samples rate: the mode says which applies
        f.update(mode.fields())
        if mode.end is not None:
            end = round(float(res.time[mode.end]), 9)
            if "end_offset" not in f:
                f["end_offset"] = end
                found.append((f["joint"], end))
            elif ended_by is not None and end < ended_by["onset_offset"] - quiet:
                _ended_before(f, ended_by, end, pending, found)
                ended_by = None
        if ended_by is not None and f["type"] == "actuator" and res.observer == "momentum":
            back = level_end(res, j, k0, _sample(res, ended_by["onset_offset"]), f["size"], quiet)
            if back is not None and res.time[back] < ended_by["onset_offset"] - quiet:
                for key in mode.fields():  # the figures read up to the end found
                    if key != "size":
                        f.pop(key, None)
                mode = classify(log, res, model, inertia, j, f["type"], k0, back, f["size"])
                f.update(mode.fields())
                _ended_before(f, ended_by, round(float(res.time[back]), 9), pending, found)
        for key in FIGURES:
            if isinstance(f.get(key), float):
                f[key] = significant(f[key])
        _unestimated(f)
        if between is not None:
            between()
    faults = kept
    for a in alarms:
        a["cause_type"] = a["type"]
        a["type"] = "consequence"
        a.pop("rate", None)
        a["size"] = significant(a["size"])
        _unestimated(a)
    for ev in faults + alarms:
        if "end_offset" in ev:
            ev["end_time"] = round(float(res.start_time) + ev["end_offset"], 9)
        if is_absolute(report.get("start_time")):
            ev["onset_iso"] = iso_sample(ev["onset_time"], res.sample_time)
            if "end_time" in ev:
                ev["end_iso"] = iso_sample(ev["end_time"], res.sample_time)
    faults.sort(key=lambda f: f["onset_offset"])
    alarms.sort(key=lambda f: f["onset_offset"])
    report["faults"], report["alarms"] = faults, alarms
    _joint_statuses(report.get("joints", []), faults, alarms)
    return report


def _joint_statuses(
    joints: list[dict[str, Any]], faults: list[dict[str, Any]], alarms: list[dict[str, Any]]
) -> None:
    """Each joint's status from the faults and alarms left (a fault found to be another's
    end leaves its joint an alarm or ok), and its peaks to four significant digits."""
    faulty = {f["joint"] for f in faults}
    for j in joints:
        if j["status"] == "alarm" and j["joint"] in faulty:
            j["status"] = "fault"
        elif j["status"] == "fault" and j["joint"] not in faulty:
            j["status"] = "alarm" if any(a["joint"] == j["joint"] for a in alarms) else "ok"
        if "peak_over_threshold" in j:
            j["peak_over_threshold"] = significant(j["peak_over_threshold"])
        if "peaks" in j:
            j["peaks"] = {c: significant(x) for c, x in j["peaks"].items()}


def _unestimated(ev: dict[str, Any]) -> None:
    """A figure the readings could not give (NaN: no readings before an onset at the log's
    start to measure a bias from) is null, and ``unestimated`` names it with the reason."""
    missing = [k for k in FIGURES if isinstance(ev.get(k), float) and not math.isfinite(ev[k])]
    for k in missing:
        ev[k] = None
    if missing:
        ev["unestimated"] = {
            "figures": missing,
            "reason": "too few readings around the onset (the log's start, or a gap)",
        }


def _ended_before(
    f: dict[str, Any],
    later: dict[str, Any],
    end: float,
    pending: list[dict[str, Any]],
    found: list[tuple[str, float]],
) -> None:
    """Fault ``f`` ended at ``end``, well before the later event of its joint that was taken
    for its end: that event (the next collision on the joint) is a fault of its own."""
    f["end_offset"] = end
    found.append((f["joint"], end))
    pending.append(later)
    pending.sort(key=lambda g: g["onset_offset"])


def level_end(res: Residuals, j: int, k0: int, stop: int, size: float, quiet: float) -> int | None:
    """The first sample after onset ``k0`` (and before ``stop``) from which joint ``j``'s
    momentum residual r is back within a quarter of the fault's ``size`` of its level before
    the onset, and stays there for ``quiet`` seconds: where a torque error of that size has
    gone (r is its low-pass, :mod:`tdofdi_cli.momentum`); None when it does not come back."""
    n = len(res.joints)
    r = res.values[:, n + j]
    pre = r[max(0, k0 - 20) : k0]
    pre = pre[np.isfinite(pre)]
    base = float(np.median(pre)) if pre.size else 0.0
    if not (math.isfinite(size) and size != 0.0) or stop <= k0 + 1:
        return None
    seg = r[k0:stop]
    near = np.isfinite(seg) & (np.abs(seg - base) < 0.25 * abs(size))
    t = res.time[k0:stop]
    edges = np.flatnonzero(np.diff(np.r_[0, near.astype(np.int8), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        if a > 0 and t[b - 1] - t[a] >= quiet:
            return k0 + int(a)
    return None


def _sample(res: Residuals, offset: float) -> int:
    k = int(np.searchsorted(res.time, offset - 1e-9))
    return min(k, len(res.time) - 1)


def _ends(
    faults: list[dict[str, Any]], alarms: list[dict[str, Any]], quiet: float = 0.0
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Faults with their ends; the alarms that are not a fault's own later events. An
    actuator event that starts within ``quiet`` seconds (the time that separates events) of
    another joint's sensor fault is that fault's consequence: the model is evaluated at the
    wrong reading, which moves every joint's torque residual through M̂(q), C and g."""
    from tdofdi_cli.modes import undoes

    # the slow channel's echo of a fault (detect.py) stays a consequence, even of its own joint
    echo = [a for a in alarms if a.pop("echo", False)]
    alarms = [a for a in alarms if a not in echo]
    own = sorted(
        (a for a in alarms if a.get("caused_by") == a["joint"]), key=lambda a: a["onset_offset"]
    )
    rest = [a for a in alarms if a.get("caused_by") != a["joint"]] + echo
    out = sorted(faults, key=lambda f: f["onset_offset"])
    for a in own:
        a = {k: v for k, v in a.items() if k != "caused_by"}
        mine = [f for f in out if (f["joint"], f["type"]) == (a["joint"], a["type"])]
        mine = [f for f in mine if f["onset_offset"] < a["onset_offset"]]
        last = mine[-1] if mine else None
        if last is not None and "end_offset" not in last and undoes(last, a):
            last["end_offset"] = a["onset_offset"]
            last["_ended_by"] = a  # a fault of its own if the mode finds an earlier end
        else:  # growing, or back after its end: a fault of its own
            out.append(a)
            out.sort(key=lambda f: f["onset_offset"])
    sensors = [f for f in out if f["type"] == "sensor"]
    kept: list[dict[str, Any]] = []
    for f in out:
        cause = _open_sensor_fault(kept, f) or _coinciding_sensor_fault(sensors, f, quiet)
        if cause is None:
            kept.append(f)
        else:
            rest.append({**f, "type": "sensor", "caused_by": cause["joint"]})
    return kept, rest


def _open_sensor_fault(before: list[dict[str, Any]], f: dict[str, Any]) -> dict[str, Any] | None:
    """The sensor fault of ``f``'s joint among ``before`` that has not ended by ``f``'s onset,
    when ``f`` is an actuator event."""
    if f["type"] != "actuator":
        return None
    for s in before:
        if s["type"] == "sensor" and s["joint"] == f["joint"]:
            if s.get("end_offset", math.inf) > f["onset_offset"]:
                return s
    return None


def _coinciding_sensor_fault(
    sensors: list[dict[str, Any]], f: dict[str, Any], quiet: float
) -> dict[str, Any] | None:
    """The sensor fault of another joint whose onset is within ``quiet`` seconds of
    actuator event ``f``'s (before or after it: an actuator's onset is placed a row before
    the change of e it makes, a reading's on it)."""
    if f["type"] != "actuator":
        return None
    for s in sensors:
        if s["joint"] != f["joint"] and abs(s["onset_offset"] - f["onset_offset"]) <= quiet:
            return s
    return None
