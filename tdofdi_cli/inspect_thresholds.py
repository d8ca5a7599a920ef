"""``tdofdi inspect THRESHOLDS.json``: what a thresholds file holds, for people and scripts.

A thresholds file is recognised by its content (a JSON object with ``tdofdi_thresholds``),
whatever its name. :func:`describe_thresholds` gives the ``--format json`` object: the model
and joints, the sample time, the observer and detector options, how the bounds were made,
the bounds per component (with their unit), the calibration logs and, when the file recorded
a leave-one-out check, the false alarms it found and their rate per hour of held-out runs
(the expected false-alarm rate on runs like the calibration runs) with its 95 % upper
bound (Poisson: 3 alarms per held-out duration when none was seen).
"""

from __future__ import annotations

import copy
import math
import os
from typing import Any

_UNITS = {"r_pos": "rad"}  # every other statistic is a torque, N m


def looks_like_thresholds(path: str) -> bool:
    """Whether ``path`` is a JSON object naming itself a tdofdi thresholds file."""
    if path == "-" or not os.path.isfile(path):
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return head.lstrip().startswith(b"{") and b'"tdofdi_thresholds"' in head


def describe_thresholds(path: str) -> dict[str, Any]:
    """The inspect report of a thresholds file (load_thresholds' error when it is damaged)."""
    from tdofdi_cli.thresholds import Thresholds, read_thresholds_json

    raw = read_thresholds_json(path)
    th = Thresholds.from_dict(copy.deepcopy(raw), source=path)
    floor = None if th.floor is None else [float(x) for x in th.floor]
    bounds = [
        {
            "component": comp,
            "unit": _UNITS.get(comp.split(".", 1)[0], "N m"),
            "lower": float(lo),
            "upper": float(hi),
            "floor": None if floor is None else floor[i],
        }
        for i, (comp, lo, hi) in enumerate(zip(th.components, th.lower, th.upper))
    ]
    stats = th.statistics or {}
    logs = [
        {
            "log": entry.get("log"),
            "samples": entry.get("samples"),
            "sample_time": entry.get("sample_time"),
            "duration": _duration(entry),
        }
        for entry in stats.get("logs", [])
    ]
    return {
        "file": path,
        "format": "thresholds",
        "version": raw.get("tdofdi_thresholds"),
        "tool_version": raw.get("tool_version"),
        "created": th.created or None,
        "size_bytes": os.path.getsize(path),
        "model": th.config.get("model"),
        "joints": th.joints,
        "sample_time": th.sample_time,
        "observer": th.config.get("observer"),
        "detector": th.config.get("detector"),
        "calibration": {"method": th.method, "margin": th.margin, "quantile": th.quantile},
        "bounds": bounds,
        "calibration_logs": logs,
        "samples": stats.get("samples"),
        "still_joints": stats.get("still_joints"),
        "leave_one_out": th.leave_one_out,
        "false_alarms": _false_alarms(th.leave_one_out, logs),
    }


def _duration(entry: dict[str, Any]) -> float | None:
    n, T = entry.get("samples"), entry.get("sample_time")
    return None if n is None or T is None else float(n) * float(T)


def _false_alarms(loo: list[dict[str, Any]], logs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Alarms of the leave-one-out check and their rate per hour of held-out runs."""
    if not loo:
        return None
    length = {entry["log"]: entry["duration"] for entry in logs}
    seconds = [length.get(entry.get("log")) for entry in loo]
    total = None if any(s is None for s in seconds) else float(sum(s for s in seconds if s))
    alarms = int(sum(int(entry.get("alarms") or 0) for entry in loo))
    return {
        "alarms": alarms,
        "logs": len(loo),
        "logs_with_alarms": sum(1 for entry in loo if entry.get("alarms")),
        "duration": total,
        "rate_per_hour": None if not total else alarms / total * 3600.0,
        "rate_upper_95_per_hour": None if not total else poisson_upper(alarms) / total * 3600.0,
    }


def poisson_upper(n: int, confidence: float = 0.95) -> float:
    """Upper confidence bound of a Poisson mean after ``n`` events (3.0 for n = 0 at 95 %):
    the lambda with P(X <= n; lambda) = 1 - confidence, by bisection."""

    def cdf(lam: float) -> float:
        term = total = math.exp(-lam)
        for k in range(1, n + 1):
            term *= lam / k
            total += term
        return total

    lo, hi = 0.0, 10.0 + 10.0 * n
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cdf(mid) > 1.0 - confidence:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
