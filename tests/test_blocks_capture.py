"""Event windows captured during the block pass: a long CSV file
with many events is parsed once (its time base; the values it parsed are spilled to a
temporary file for the block pass, ``logs/spill.py``), or twice when the temporary folder
has no room, never again for the events' windows, and nothing of an event is computed
twice; the report is the whole log's.

The cases the capture must get right: windows whose margin reaches back into the block
before, events whose crossings are spread over several blocks, and a jump measured from the
readings before a run of rows that began far back (more rows back than the capture holds).
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from tdofdi_cli import blocks
from tdofdi_cli.logs.csvlog import CsvReader
from tdofdi_cli.logs.stream import StreamedLog
from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings

from .blockcases import EDGE, healthy_thresholds, streaming
from .conftest import write_csv
from .synthetic import kinematic_log

__all__ = ["streaming"]  # the fixture, used by name


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.load()


ROWS = 5 * EDGE + 3000


@pytest.fixture(scope="module")
def case(model, tmp_path_factory):
    """(the many-events log on disk, thresholds from a healthy log on disk), made once."""
    d = tmp_path_factory.mktemp("capture")
    log, _ = _many_events(model)
    return write_csv(d / "many-events.csv", log), healthy_thresholds(model, d, 1e-3)


@pytest.fixture
def spies(monkeypatch):
    """Counts of the CSV parses and of the rows the capture computed again."""
    seen = {"parses": 0, "recomputed": 0}
    chunks, finish = CsvReader.chunks, blocks.WindowCapture.finish

    def counted_chunks(self):
        seen["parses"] += 1
        yield from chunks(self)

    def counted_finish(self, *args):
        out = finish(self, *args)
        seen["recomputed"] += self.recomputed
        return out

    monkeypatch.setattr(CsvReader, "chunks", counted_chunks)
    monkeypatch.setattr(blocks.WindowCapture, "finish", counted_finish)
    return seen


def _many_events(model):
    """A healthy log with a 20-period gap at row 2000, a torque pulse every 1500 rows from
    row 3000 (about 25 events, 5 of them straddling block edges), and at row 4 EDGE + 700 a
    sensor bias right before a 5-period gap: its size is the jump from the readings before
    the run that began at row 2000, 30000 rows earlier."""
    grid = np.arange(ROWS)
    grid[2000:] += 20
    k0 = 4 * EDGE + 700
    grid[k0 + 3 :] += 5
    log = kinematic_log(model, grid, 1e-3, seed=3)
    u, q = log.torque, log.position
    for a in range(3000, 4 * EDGE, 1500):
        u[a : a + 150, 1 + (a // 1500) % 3] += 9.0
    for a in (EDGE - 40, 2 * EDGE - 3, 3 * EDGE - 120):  # pulses across block edges
        u[a : a + 150, 4] -= 9.0
    q[k0:, 2] += 3e-4
    return log, k0


@pytest.mark.parametrize("room", [True, False], ids=["spilled", "no room to spill"])
def test_a_streamed_log_with_many_events_is_parsed_once(case, streaming, spies, monkeypatch, room):
    from tdofdi_cli.logs import stream

    if not room:
        monkeypatch.setattr(stream, "spill_budget", lambda: 1_000_000)  # a few chunks' worth
    path, th = case
    spies["parses"] = 0
    small = replace(Settings(), block_size=EDGE)
    streamed = Analysis(small, thresholds=th).detect(str(path), raise_errors=True)
    assert isinstance(streamed.log, StreamedLog)
    # the time base; then the values from the spill, or from the file again: never the windows
    assert spies["parses"] == (1 if room else 2)
    assert spies["recomputed"] == 0
    whole = Analysis(Settings(), thresholds=th).detect(str(path), whole=True, raise_errors=True)
    assert json.dumps(streamed.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)
    events = whole.report["faults"] + whole.report["alarms"]
    assert len(events) >= 20
    # the jump after the gap is measured from the readings before row 2000
    bias = [f for f in whole.report["faults"] if f["type"] == "sensor" and f["joint"] == "joint3"]
    assert bias and bias[0]["size"] == pytest.approx(3e-4, rel=0.3)
    # the readings 3 PRE periods before that run were kept, 30000 rows back
    kept = set(np.flatnonzero(streamed.log.position[:2100].any(axis=1)).tolist())
    assert set(range(1984, 2000)) <= kept


def test_the_block_path_in_memory_computes_no_window_again(case, spies):
    """A log read whole takes the block path when long (here: blocks of EDGE rows) and
    writes its windows from the blocks as they pass, too."""
    path, th = case
    small = replace(Settings(), block_size=EDGE)
    got = Analysis(small, thresholds=th).detect(str(path), raise_errors=True)
    assert got.blocks is not None and not isinstance(got.log, StreamedLog)
    assert spies["recomputed"] == 0
    whole = Analysis(Settings(), thresholds=th).detect(str(path), whole=True, raise_errors=True)
    assert json.dumps(got.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)


def test_windows_the_capture_lacks_are_computed_again(case, streaming, spies):
    """The capture's safety net works: with nothing captured, every window is computed
    again from the log, and the report is the same."""
    path, th = case
    small = replace(Settings(), block_size=EDGE)
    want = Analysis(small, thresholds=th).detect(str(path), raise_errors=True).report
    spies["recomputed"] = 0
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(blocks.WindowCapture, "block", lambda self, blk, over, hits: None)
        got = Analysis(small, thresholds=th).detect(str(path), raise_errors=True).report
    assert spies["recomputed"] > 3 * EDGE  # every window, and the reference rows
    assert json.dumps(got, sort_keys=True) == json.dumps(want, sort_keys=True)


def test_windows_are_joined_where_they_overlap_or_touch():
    """blocks._merged (the windows of events, the rows written) joins windows as a union of
    rows does, and windows that touch."""
    from tdofdi_cli.blocks import _merged

    rng = np.random.default_rng(3)
    for _ in range(200):
        lo = rng.integers(0, 300, size=rng.integers(1, 12))
        windows = [(int(a), int(a + rng.integers(0, 40))) for a in lo]
        rows = np.zeros(400, dtype=bool)
        for a, b in windows:
            rows[a:b] = True
        got = _merged(windows)
        back = np.zeros(400, dtype=bool)
        for a, b in got:
            back[a:b] = True
        assert np.array_equal(back, rows)
        assert all(b1 < a2 for (_, b1), (a2, _) in zip(got, got[1:]))  # apart, in order
    assert _merged([]) == [] and _merged([(5, 5)]) == [(5, 5)]


def test_a_streamed_log_without_events_says_what_its_readings_showed(model, tmp_path, streaming):
    # no event: the readings are never held in memory, yet they moved and carried torque
    log = kinematic_log(model, np.arange(ROWS), 1e-3, seed=11)
    path = write_csv(tmp_path / "healthy.csv", log)
    th = healthy_thresholds(model, tmp_path, 1e-3)
    small = replace(Settings(), block_size=EDGE)
    streamed = Analysis(small, thresholds=th).detect(str(path), raise_errors=True)
    assert isinstance(streamed.log, StreamedLog) and not streamed.report["faults"]
    assert "unobservable" not in streamed.report
    whole = Analysis(Settings(), thresholds=th).detect(str(path), whole=True, raise_errors=True)
    assert json.dumps(streamed.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)
