"""A reading identical from an onset on is a frozen reading only where the joint was moving
before: a joint at rest, or one that crept a count or two, reads the same too."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from tdofdi_cli.detect import _was_moving


def _case(q: np.ndarray, step: float = 0.0032) -> tuple[SimpleNamespace, SimpleNamespace]:
    t = np.arange(len(q)) * step
    return SimpleNamespace(position=q[:, None]), SimpleNamespace(time=t)


def test_a_reading_that_stops_after_moving_was_moving() -> None:
    q = np.concatenate([np.linspace(0.0, 0.012, 12), np.full(8, 0.012)])  # 1 mrad a row
    log, res = _case(np.round(q, 4))
    assert _was_moving(log, res, np.arange(12), 20, 0)


def test_a_joint_at_rest_or_flickering_by_a_count_was_not_moving() -> None:
    rest = np.full(20, 0.5)
    log, res = _case(rest)
    assert not _was_moving(log, res, np.arange(12), 20, 0)
    flicker = rest.copy()
    flicker[[3, 7]] += 1e-4  # one count of a 4-decimal recorder, back at once
    log, res = _case(flicker)
    assert not _was_moving(log, res, np.arange(12), 20, 0)
    creep = rest + np.concatenate([np.zeros(6), np.full(14, 1e-4)])  # one count, and stays
    log, res = _case(creep)
    assert not _was_moving(log, res, np.arange(12), 20, 0)
