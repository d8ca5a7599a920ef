"""Values no robot log can hold: infinite, or far beyond any joint's range.

A position of 1e300 rad (a unit mix-up, a memory dump, a corrupted field) would otherwise pass
as a number: residuals of 1e300, peaks printed with 300 digits, and, when every row holds it,
a constant "healthy" joint. :func:`screen` marks such fields missing (the row is then dropped
as a gap, like an empty field, with a warning saying what was found) and refuses a log where
a joint has no plausible value at all.
"""

from __future__ import annotations

import numpy as np

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.defects import RawSamples

# Far beyond any arm: 1e4 rad is 1600 turns of a continuous joint, 1e4 m of a prismatic one;
# 1e7 N m is a thousand times the largest industrial robot's base torque; 1e6 rad/s.
LIMITS = {"position": (1e4, "rad"), "torque": (1e7, "N m"), "velocity": (1e6, "rad/s")}


def screen(raw: RawSamples, path: str, joints: tuple[str, ...]) -> RawSamples:
    """Infinite or implausible position, torque and velocity fields of ``raw`` set to NaN, with
    a warning; BadLog when a joint has no finite plausible value in any row."""
    tally = Tally()
    tally.chunk(raw.time, {name: getattr(raw, name) for name in LIMITS})
    tally.finish(raw, path, joints)
    return raw


class Tally:
    """:func:`screen` over a log read chunk after chunk: each chunk's fields marked missing
    as they come, the warning and the refusal decided on the whole log (:meth:`finish`)."""

    def __init__(self) -> None:
        self.first: dict[tuple[str, str], tuple[int, float]] = {}  # (name, label): (j, value)
        self.rows_with: dict[tuple[str, str], int] = {}
        self.all_bad: dict[str, np.ndarray] = {}
        self.first_row: dict[str, np.ndarray] = {}
        self.bad_rows = 0
        self.infinite_time = 0

    def chunk(self, time: np.ndarray, values: dict[str, np.ndarray | None]) -> None:
        """Mark the chunk's implausible fields (NaN, in place) and count them."""
        rows = np.zeros(len(time), dtype=bool)
        for name, (limit, _) in LIMITS.items():
            v = values.get(name)
            if v is None or v.size == 0:
                continue
            if name not in self.first_row:
                self.first_row[name] = v[0].copy()
            infinite = np.isinf(v)
            huge = np.isfinite(v) & (np.abs(v) > limit)
            bad = infinite | huge
            dead = bad.all(axis=0)
            self.all_bad[name] = dead if name not in self.all_bad else self.all_bad[name] & dead
            if not bad.any():
                continue
            for label, mask in (("infinite", infinite), ("huge", huge)):
                if mask.any():
                    key = (name, label)
                    if key not in self.first:
                        r, j = (int(x[0]) for x in np.nonzero(mask))
                        self.first[key] = (j, float(v[r, j]))
                    self.rows_with[key] = self.rows_with.get(key, 0) + int(mask.any(axis=1).sum())
            rows |= bad.any(axis=1)
            v[bad] = np.nan
        self.bad_rows += int(rows.sum())
        inf_t = np.isinf(time)
        if inf_t.any():
            self.infinite_time += int(inf_t.sum())
            time[inf_t] = np.nan

    def finish(self, raw: RawSamples, path: str, joints: tuple[str, ...]) -> None:
        """The refusal (a joint without any plausible value) or the warning, onto ``raw``."""
        found: list[str] = []
        for name, (limit, unit) in LIMITS.items():
            dead = self.all_bad.get(name)
            if dead is not None and dead.any():
                j = int(np.flatnonzero(dead)[0])
                example = self.first_row[name][j]
                raise BadLog(
                    f"{path}: the {name} of {joints[j]} is {example:.6g} {unit} in every row: "
                    f"not a plausible {name} (|value| below {limit:g} {unit} expected; wrong "
                    "unit or column?)"
                )
            for label in ("infinite", "huge"):
                key = (name, label)
                if key not in self.first:
                    continue
                j, value = self.first[key]
                count = self.rows_with[key]
                found.append(
                    f"{count} rows with an infinite {name} (first: {joints[j]}, {value:.6g} {unit})"
                    if label == "infinite"
                    else f"{count} rows with a {name} beyond {limit:g} {unit} "
                    f"(first: {joints[j]}, {value:.6g})"
                )
        if self.infinite_time:
            found.append(f"{self.infinite_time} rows with an infinite time")
        if found:
            raw.warnings.append(
                "implausible values: " + "; ".join(found) + " (treated as missing: rows dropped)"
            )
            raw.defects["implausible_rows"] = self.bad_rows
