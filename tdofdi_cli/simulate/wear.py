"""Slow wear of a simulated robot over a sequence of daily logs (``simulate --day --wear``).

A specification ``JOINT:FIGURE=RATE@DAY`` makes the true robot's friction coefficient FIGURE
(``coulomb`` or ``viscous``) of JOINT (a name or a 1-based index) grow by RATE of its value
each day from day DAY on, linearly: on day d it is ``1 + RATE max(0, d - DAY)`` times the
URDF's. ``--friction-scale`` multiplies every joint's friction on top (the run-to-run
variation of a real arm: temperature, lubrication). The truth file records both.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tdofdi_cli.errors import BadOptions

FIGURES = ("coulomb", "viscous")
DAY_SECONDS = 86400.0
FORMAT_HINT = "JOINT:FIGURE=RATE@DAY, e.g. joint2:coulomb=0.01@20"


class WearSpecError(ValueError):
    """A wear specification that does not parse."""


@dataclass(frozen=True)
class Wear:
    """One joint's friction coefficient growing by ``rate`` (a fraction) a day from ``start``."""

    joint: str | int
    figure: str
    rate: float
    start: float

    @property
    def spec(self) -> str:
        return f"{self.joint}:{self.figure}={self.rate:g}@{self.start:g}"

    def factor(self, day: float) -> float:
        """The coefficient on ``day`` over its value before the wear started."""
        return 1.0 + self.rate * max(0.0, day - self.start)


def parse_wear(text: str) -> Wear:
    """``JOINT:FIGURE=RATE@DAY`` (see the module docstring)."""
    joint, colon, rest = text.strip().rpartition(":")
    figure, eq, numbers = rest.partition("=")
    rate_text, at, start_text = numbers.partition("@")
    figure = figure.strip().lower()
    if not (colon and eq and at and joint.strip()):
        raise WearSpecError(f"wear {text!r} is not {FORMAT_HINT}")
    if figure not in FIGURES:
        raise WearSpecError(f"wear {text!r}: FIGURE must be one of {', '.join(FIGURES)}")
    try:
        rate, start = float(rate_text), float(start_text)
    except ValueError:
        raise WearSpecError(f"wear {text!r}: RATE and DAY must be numbers") from None
    if not (np.isfinite(rate) and np.isfinite(start)) or rate < -1.0 or start < 0:
        raise WearSpecError(f"wear {text!r}: RATE must be finite and >= -1, DAY >= 0")
    joint = joint.strip()
    return Wear(int(joint) if joint.isdigit() else joint, figure, rate, start)


def _index(w: Wear, joints: Sequence[str]) -> int:
    if isinstance(w.joint, int):
        if not 1 <= w.joint <= len(joints):
            raise BadOptions(f"wear {w.spec!r}: joint index {w.joint} is out of 1..{len(joints)}")
        return w.joint - 1
    if w.joint not in joints:
        raise BadOptions(f"wear {w.spec!r}: no joint {w.joint!r}; joints: {', '.join(joints)}")
    return list(joints).index(w.joint)


def worn_friction(
    wears: Sequence[Wear],
    day: float,
    joints: Sequence[str],
    viscous: np.ndarray,
    coulomb: np.ndarray,
    scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """The true robot's viscous and Coulomb friction (log order) on ``day``, from the
    unworn ``viscous`` and ``coulomb``, and the truth of each wear."""
    out = {"viscous": np.asarray(viscous, float) * scale, "coulomb": np.asarray(coulomb, float)}
    out["coulomb"] = out["coulomb"] * scale
    truth = []
    for w in wears:
        i = _index(w, joints)
        f = w.factor(day)
        out[w.figure][i] *= f
        truth.append(
            {
                "joint": joints[i],
                "figure": f"friction_{w.figure}",
                "rate_per_day": w.rate,
                "from_day": w.start,
                "factor": f,
                "value": float(out[w.figure][i]),
            }
        )
    return out["viscous"], out["coulomb"], truth
