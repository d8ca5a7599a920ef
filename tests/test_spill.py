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


def test_paged_zeros_keep_their_values_when_their_pages_are_let_go() -> None:
    """A paged array (a streamed log's readings, the event windows) is zeros where never
    written; release lets the process's pages go and a read brings back what was written."""
    from tdofdi_cli.logs.spill import paged_zeros, release

    a = paged_zeros((200_000, 6))
    flags = paged_zeros((200_000, 6), dtype=bool)
    a[1000:3000] = np.arange(12_000.0).reshape(2000, 6)
    flags[5] = True
    release(a, flags, None, np.zeros(3))  # plain arrays and None: nothing to do
    assert np.array_equal(a[1000:3000], np.arange(12_000.0).reshape(2000, 6))
    assert a[:1000].sum() == 0 and a[3000:].sum() == 0
    assert flags[5].all() and flags.sum() == 6


def test_released_pages_leave_the_process() -> None:
    """The written pages of a paged array are no longer resident once released (Linux:
    /proc/self/status), and its values stay."""
    import pathlib

    from tdofdi_cli.logs.spill import paged_zeros, release

    status = pathlib.Path("/proc/self/status")
    if not status.exists():
        pytest.skip("no /proc/self/status")

    def resident_file_kib() -> int:
        for line in status.read_text().splitlines():
            if line.startswith("RssFile:"):
                return int(line.split()[1])
        pytest.skip("no RssFile in /proc/self/status")

    if spill_module.spill_budget() < 2**27:
        pytest.skip("the temporary folder has no room for a file-backed array")
    a = paged_zeros((1_000_000, 8))  # 64 MB, sparse
    before = resident_file_kib()
    a[::4] = 1.0  # every page written
    written = resident_file_kib()
    release(a)
    after = resident_file_kib()
    assert written - before > 50_000  # KiB: the pages were the process's
    assert after - before < 8_000
    assert a[::4].all() and not a[1::4].any()


@pytest.mark.parametrize("room", [True, False])
def test_a_column_appended_in_pieces_is_one_array(monkeypatch, room):
    """A Column (a streamed log's stamps and flags, of a length known at the end): the
    values appended, in one writable array, file-backed when the temporary folder has room,
    in memory when not; rows of a width too."""
    from tdofdi_cli.logs.spill import Column, paged

    if not room:
        monkeypatch.setattr(spill_module, "spill_budget", lambda: 10)
    c = Column(np.int64)
    for a in range(0, 1000, 300):
        c.add(np.arange(a, min(a + 300, 1000)))
    x = c.array()
    assert np.array_equal(x, np.arange(1000)) and paged(x) == room
    x[0] = -1  # writable (a time column is overwritten in place)
    assert x[0] == -1
    rows = Column(np.int64, width=2)
    rows.add(np.zeros((0, 2)))
    assert rows.array().shape == (0, 2)
    rows.add(np.arange(6).reshape(3, 2))
    rows.add(np.arange(6, 10).reshape(2, 2))
    assert np.array_equal(rows.array(), np.arange(10).reshape(5, 2))
    rows.close()
    assert np.array_equal(x[1:], np.arange(1, 1000))  # mapped arrays outlive their file


def test_log_sized_arrays_are_file_backed_and_tidied(monkeypatch):
    """log_zeros: in memory below PAGED_FROM values, file-backed from it; tidy lets the
    pages of every file-backed array go, and their values stay."""
    from tdofdi_cli.logs.spill import PAGED_FROM, log_zeros, paged, tidy

    assert not paged(log_zeros(PAGED_FROM - 1)) and paged(log_zeros(PAGED_FROM))
    monkeypatch.setattr(spill_module, "PAGED_FROM", 0)
    g = log_zeros((50_000, 2), np.int64)
    g[:, 1] = np.arange(50_000)
    tidy()
    assert paged(g) and g.shape == (50_000, 2) and np.array_equal(g[:, 1], np.arange(50_000))


def test_file_backed_maps_stay_within_half_the_free_space_together(monkeypatch):
    import gc
    from collections import namedtuple

    Usage = namedtuple("Usage", "total used free")
    monkeypatch.setattr(spill_module.shutil, "disk_usage", lambda _: Usage(0, 0, 100 << 20))
    gc.collect()
    before = spill_module.mapped_bytes()
    a = spill_module.paged_zeros((4 << 20,))  # 32 MiB of 50: file-backed
    assert spill_module.mapped_bytes() - before == 32 << 20
    # another 32 MiB would take the maps past half the free space, where a page written to
    # a full disk ends the process: in memory instead
    b = spill_module.paged_zeros((4 << 20,))
    assert spill_module.mapped_bytes() - before == 32 << 20
    b[-1] = 1.0
    assert b.sum() == 1.0 and a.sum() == 0.0
    del a
    gc.collect()
    c = spill_module.paged_zeros((4 << 20,))  # room again
    assert spill_module.mapped_bytes() - before == 32 << 20
    del b, c
