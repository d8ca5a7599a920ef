"""The spill of a streamed log's values (``logs/spill.py``): the rows come back bit for bit,
NaN and all, in chunks of any size; over its budget it gives up for good, and the log is
then parsed again (tests/test_blocks_capture.py runs both through ``detect``)."""

from __future__ import annotations

import numpy as np
import pytest

from tdofdi_cli.logs import spill as spill_module
from tdofdi_cli.logs.spill import Spill


@pytest.mark.parametrize("velocity", [False, True])
def test_rows_come_back_bit_for_bit(monkeypatch, velocity):
    monkeypatch.setattr(spill_module, "READ_ROWS", 7)
    rng = np.random.default_rng(0)
    n = 3
    rows = rng.normal(size=(40, 3 * n))
    rows[5, 1], rows[6, 4], rows[9, 2] = np.nan, np.inf, -0.0
    s = Spill(budget=10**6)
    for a in range(0, 40, 11):  # chunks of 11 rows in, of 7 rows out
        part = rows[a : a + 11]
        s.add(part[:, :n], part[:, n : 2 * n], part[:, 2 * n :] if velocity else None)
    assert s.complete and s.rows == 40
    got = list(s.chunks())
    assert [c[0] for c in got] == list(range(0, 40, 7))
    back = np.vstack([np.hstack([c[1], c[2]] + ([c[3]] if velocity else [])) for c in got])
    want = rows if velocity else rows[:, : 2 * n]
    assert back.tobytes() == want.tobytes()
    assert list(s.chunks())[2][0] == 14  # read again from the start


def test_over_its_budget_a_spill_gives_up_for_good():
    s = Spill(budget=2 * 10 * 2 * 8)  # two chunks of 10 rows, 2 joints, no velocities
    for _ in range(3):
        s.add(np.zeros((10, 2)), np.zeros((10, 2)), None)
    assert not s.complete
    s.add(np.zeros((1, 2)), np.zeros((1, 2)), None)
    assert not s.complete
    assert not Spill(budget=0).complete  # nothing added: no spill
