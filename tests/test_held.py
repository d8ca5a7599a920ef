"""The held channel: where a joint is held still, and a push on an arm at rest that only it
sees, through the command line on a host-recorded draw of the class."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.channels import HELD_RANGE, held, held_rows, running_range

from .helpers import run
from .hostclass import draw


@pytest.mark.parametrize("rows", [1, 2, 3, 7, 8, 50])
def test_the_running_range_is_the_range_of_the_last_rows(rows: int) -> None:
    x = np.random.default_rng(rows).normal(size=(300, 2))
    x[100, 1] = np.nan
    got = running_range(x, rows)
    want = np.array(
        [[np.ptp(x[max(0, k - rows + 1) : k + 1, j]) for j in range(2)] for k in range(300)]
    )
    np.testing.assert_array_equal(got, want)


def _held(q: np.ndarray, inertia: np.ndarray, row0: int = 0) -> np.ndarray:
    return held(q, inertia, step=0.01, lag=0.0, row0=row0)


def test_a_joint_is_held_where_it_and_what_couples_into_it_stay_still() -> None:
    rows = held_rows(0.01, 0.0)
    t = np.arange(400) * 0.01
    still = np.zeros_like(t)
    moving = 0.2 * np.clip(t - 2.0, 0.0, None)  # joint 1 moves from 2 s on
    q = np.column_stack([still, moving])
    heavy = np.array([[1.0, 0.5], [0.5, 0.05]])  # joint 1 couples hard into joint 0
    light = np.array([[1.0, 0.001], [0.001, 0.05]])  # a wrist on a shoulder: hardly
    mask = _held(q, heavy)
    assert not mask[: rows - 1].any()  # no window of rows yet
    assert mask[rows - 1 : 200].all()  # both still
    moved = np.flatnonzero(running_range(q[:, 1:], rows)[:, 0] > HELD_RANGE)
    assert not mask[moved[0] :, 1].any()  # joint 1 moves
    assert not mask[moved[0] + 50 :, 0].any()  # its motion couples into joint 0
    assert _held(q, light)[rows - 1 :, 0].all()  # a light joint's motion does not
    # a block's rows from row0 on, with the rows before it: the whole log's mask
    lo = 150
    np.testing.assert_array_equal(_held(q[lo:], heavy, row0=lo)[rows:], mask[lo + rows :])


def test_a_reading_that_hunts_within_the_range_is_held() -> None:
    q = np.zeros((300, 1))
    q[::7, 0] = 0.4 * HELD_RANGE  # a count or two of hunting about the set point
    assert _held(q, np.eye(1))[held_rows(0.01, 0.0) - 1 :].all()


@pytest.mark.slow
def test_a_push_on_an_arm_at_rest_under_the_motion_bound_is_found_on_the_held_channel(
    tmp_path: Path,
) -> None:
    # A simulated UR10e (Coulomb friction the model lacks) on host recorders: the slow
    # channel's bound is the model's error over the motion; a 24 N m push on the shoulder
    # lift during the hold reaches 0.75 of it.
    d = draw(321, tmp_path / "draw")
    assert d.source == "sim"
    th = tmp_path / "th.json"
    cal = run("-q", "calibrate", *d.model, *map(str, d.calibration), "-o", str(th))
    assert cal.exit_code == 0, cal.output
    cases = {c.path.name: c for c in d.cases}
    push = cases["push.csv"]
    res = run("-q", "detect", "--thresholds", str(th), "--format", "json", str(push.path))
    (report,) = json.loads(res.stdout)
    assert res.exit_code == 1
    (fault,) = report["faults"]
    assert fault["joint"] == push.truth.joint and fault["type"] == "actuator"
    assert fault["channel"] == "h_tau"
    assert abs(fault["onset_offset"] - push.truth.onset) <= 0.1
    (joint,) = [j for j in report["joints"] if j["joint"] == push.truth.joint]
    assert joint["peaks"]["s_tau"] < 1.0  # the motion's bound hides it
    healthy = run("-q", "detect", "--thresholds", str(th), str(cases["healthy.csv"].path))
    assert healthy.exit_code == 0, healthy.output
