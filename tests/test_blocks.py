"""Block-wise detection: a log longer than ``block_size`` rows is observed,
monitored and detected block by block (``tdofdi_cli.blocks``), and gives what the whole-log
path gives: the same statistics bit for bit, the same report, the same residual files.

Logs are written to disk and read back as users' logs are, with the block edges (every 8192
rows here, the smallest block) placed at gaps, at fault onsets, inside events, under
timestamp jitter, on a sub-sampled logger's log, among repeated samples, and with a fault
that lasts to the end of the log. Memory is the benchmark's to show
(``python benchmarks/end_to_end.py --only rss``), not a test's.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli.blocks import BlockPath
from tdofdi_cli.channels import statistics
from tdofdi_cli.export import write_residuals_csv
from tdofdi_cli.logs import spill
from tdofdi_cli.model import NominalModel
from tdofdi_cli.pipeline import Analysis
from tdofdi_cli.settings import Settings
from tdofdi_cli.thresholds import Thresholds

from .blockcases import EDGE, block_case, defective, healthy_thresholds, streaming
from .conftest import write_csv
from .helpers import run, slow_unless
from .synthetic import kinematic_log

__all__ = ["streaming"]  # the fixture, used by name


@pytest.fixture(scope="module")
def model() -> NominalModel:
    return NominalModel.load()


class Shared:
    """The module's logs and thresholds, each written to disk (or calibrated from a file on
    disk) once, in one folder, and read back by every test that uses it: the cases are
    deterministic, so every test sees the file it would have written itself. Both
    calibrations (1 ms; 2 ms logged every 5) are made here, before any test streams."""

    def __init__(self, model: NominalModel, folder: Path) -> None:
        self.model, self.folder = model, folder
        self._logs: dict[str, tuple[Path, float, int]] = {}
        self._thresholds = {
            (T, every): healthy_thresholds(model, folder, T, every)
            for T, every in ((1e-3, 1), (2e-3, 5))
        }

    def written(self, name: str) -> tuple[Path, float, int]:
        if name not in self._logs:
            self._logs[name] = _written(self.model, self.folder, name)
        return self._logs[name]

    def thresholds(self, T: float, every: int = 1) -> Thresholds:
        return self._thresholds[T, every]


@pytest.fixture(scope="module")
def shared(model: NominalModel, tmp_path_factory: pytest.TempPathFactory) -> Shared:
    return Shared(model, tmp_path_factory.mktemp("blocks"))


CASES = ["gaps at edges", "onsets at edges", "events across edges", "jitter", "sub-sampled"]


def _written(model: NominalModel, tmp: Path, name: str) -> tuple[Path, float, int]:
    log, T, every = block_case(model, name)
    if name == "jitter":  # stamps within ±0.2 periods of their grid points
        rng = np.random.default_rng(5)
        log = replace(log, time=log.time + rng.uniform(-0.2, 0.2, log.samples) * T)
    path = tmp / (name.replace(" ", "-") + ".csv")
    return write_csv(path, log), T, every


def _both(settings: Settings, th, path: Path):
    whole = Analysis(settings, thresholds=th).detect(str(path), whole=True, raise_errors=True)
    small = replace(settings, block_size=EDGE)
    blocks = Analysis(small, thresholds=th).detect(str(path), raise_errors=True)
    return whole, blocks


# Every case of CASES runs in the quick suite in one of the tests below (onsets at edges in
# the command-line test and in test_mcap_stream.py); the rest of each sweep with ``-m slow``.
QUICK_BLOCKS = ("gaps at edges", "jitter", "sub-sampled")


@pytest.mark.parametrize("name", slow_unless(QUICK_BLOCKS, CASES))
def test_block_path_gives_the_whole_logs_report_and_numbers(model, shared, name):
    path, T, every = shared.written(name)
    th = shared.thresholds(T, every)
    whole, blocks = _both(Settings(), th, path)
    assert blocks.residuals is None and blocks.blocks is not None  # the block path ran
    assert whole.residuals is not None and whole.log is not None
    assert whole.log.samples > 3 * EDGE
    assert json.dumps(blocks.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)
    if name != "events across edges":
        assert whole.report["status"] == "fault"
    assert whole.report["faults"] or whole.report["alarms"]
    # the statistics of every block, bit for bit those of the whole log
    stats = statistics(whole.residuals, groups=len(th.components) // model.n)
    pieces = list(blocks.blocks.blocks())
    assert [p.start for p in pieces] == list(range(0, whole.log.samples, EDGE))
    got = np.vstack([p.stats for p in pieces])
    assert np.array_equal(got, stats, equal_nan=True)
    pred = np.vstack([p.residuals.prediction for p in pieces])
    assert np.array_equal(pred, whole.residuals.prediction, equal_nan=True)


def test_the_residual_csv_is_the_same_text_block_by_block(shared):
    path, _, _ = shared.written("gaps at edges")
    analysis = Analysis(replace(Settings(), block_size=EDGE))
    jlog = analysis.read(str(path))
    pieces = analysis.residual_pieces(jlog)
    assert not isinstance(pieces, list)  # a generator: one block after the other
    import io

    a, b = io.StringIO(), io.StringIO()
    write_residuals_csv(pieces, a)
    write_residuals_csv(analysis.residuals(jlog), b)
    assert a.getvalue() == b.getvalue()
    assert a.getvalue().count("\n") == jlog.samples + 1


def test_repeated_samples_at_block_edges(model, shared, tmp_path):
    """Rows logged twice (the same stamp and values) around the edges: the reader drops
    them, and the edges fall on the rows that remain."""
    log, T, _ = block_case(model, "onsets at edges")
    rows = np.arange(log.samples)
    twice = np.sort(np.r_[rows, [EDGE - 1, EDGE, 2 * EDGE - 2, 2 * EDGE + 3, 2 * EDGE + 3]])
    dup = replace(log, time=log.time[twice], position=log.position[twice], torque=log.torque[twice])
    path = write_csv(tmp_path / "repeated.csv", dup)
    th = shared.thresholds(T)
    whole, blocks = _both(Settings(), th, path)
    assert blocks.blocks is not None
    assert "repeat" in " ".join(whole.report["warnings"])
    assert json.dumps(blocks.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)
    assert whole.report["status"] == "fault"


def test_long_logs_take_the_block_path_by_default_and_short_ones_the_whole(model):
    log = kinematic_log(model, np.arange(2 * EDGE))
    default = Analysis(Settings())
    assert default.block_path(log) is None  # shorter than the default block size
    small = Analysis(replace(Settings(), block_size=EDGE))
    path = small.block_path(log)
    assert isinstance(path, BlockPath) and path.block == EDGE
    reference = Analysis(replace(Settings(), block_size=EDGE, implementation="reference"))
    assert reference.block_path(log) is None  # eq. (19) sample by sample: the whole log


def test_detect_and_residuals_commands_with_a_small_block_size(shared, tmp_path):
    """Through the command line: a settings file with ``block_size = 8192`` against the
    default (the whole-log path for this log): the same report on stdout, the same residual
    MCAP and CSV files."""
    path, _, _ = shared.written("onsets at edges")
    healthy = shared.folder / "healthy-0.001-1.csv"  # the 1 ms calibration's log, on disk
    th = tmp_path / "th.json"
    r = run("-q", "calibrate", str(healthy), "-o", str(th))
    assert r.exit_code == 0, r.output
    small = tmp_path / "small.toml"
    small.write_text(f"block_size = {EDGE}\n")
    plain = tmp_path / "plain.toml"
    plain.write_text("")
    out = {}
    for name, config in (("small", small), ("plain", plain)):
        mcap, csv = tmp_path / f"{name}.mcap", tmp_path / f"{name}.csv"
        det = [*("detect", "--config", str(config), "--thresholds", str(th), "--format", "json")]
        r = run(*det, str(path), "--residuals-out", str(mcap), catch_exceptions=True)
        assert r.exit_code == 1, r.output  # a fault
        res = ["residuals", "--config", str(config), str(path), "-o", str(csv)]
        r2 = run(*res)
        assert r2.exit_code == 0, r2.output
        out[name] = (r.stdout, mcap.read_bytes(), csv.read_bytes())
    assert out["small"][0] == out["plain"][0]
    assert json.loads(out["small"][0])[0]["faults"]
    assert out["small"][1] == out["plain"][1]
    assert out["small"][2] == out["plain"][2]


# -- long CSV files: the time base from one pass, the values block by block -----------------
# (positions repeated with their own stamp and other torques, without logged velocities, are
# a sample on any clock: the log streams)
STREAMED = [
    *CASES,
    "nan rows",
    "implausible",
    "gzip",
    "repeated positions",
    "repeated positions, jittery clock",
]
# (read whole: sorting moves rows; a row that repeats its stamp and readings, or its
# positions and torques)
WHOLE = ["out of order", "repeated", "repeated reading"]


# quick: a plain CSV, a gzip-compressed one and one read whole
QUICK_STREAMED = ("events across edges", "gzip", "out of order")


@pytest.mark.parametrize("name", slow_unless(QUICK_STREAMED, STREAMED + WHOLE))
def test_a_streamed_log_gives_the_whole_logs_report(model, shared, tmp_path, streaming, name):
    from tdofdi_cli.logs.stream import StreamedLog

    base = name if name in CASES else "onsets at edges"
    path, T, every = shared.written(base)
    if name not in CASES:
        log, T, every = block_case(model, base)
        path = write_csv(tmp_path / "defective.csv", defective(log, name))
    if name == "gzip":
        import gzip

        gz = tmp_path / "log.csv.gz"
        gz.write_bytes(gzip.compress(path.read_bytes()))
        path = gz
    th = shared.thresholds(T, every)
    whole, blocks = _both(Settings(), th, path)
    assert isinstance(blocks.log, StreamedLog) == (name in STREAMED)
    assert spill.paged(blocks.log.time) and spill.paged(blocks.log.grid)
    assert blocks.blocks is not None
    assert json.dumps(blocks.report, sort_keys=True) == json.dumps(whole.report, sort_keys=True)
    assert whole.report["status"] == "fault" or name == "events across edges"
    if name in ("nan rows", "implausible", "repeated"):
        assert len(whole.report["warnings"]) > len(json.loads(json.dumps([])))
    # the residuals written from the streamed log: the whole log's text
    import io

    analysis = Analysis(replace(Settings(), block_size=EDGE))
    a, b = io.StringIO(), io.StringIO()
    write_residuals_csv(analysis.residual_pieces(analysis.read(str(path), stream=True)), a)
    write_residuals_csv(Analysis(Settings()).residuals(analysis.read(str(path))), b)
    assert a.getvalue() == b.getvalue()


def test_a_frozen_readings_end_is_read_from_the_file_past_the_rows_held(model, tmp_path, streaming):
    """A sensor frozen from block 2 to block 4: the streamed log finds where it moves again
    (modes' freeze end) from the file, as the whole log does from its rows."""
    log, _, _ = block_case(model, "events across edges")
    q = log.position.copy()
    a, b = EDGE + 500, 3 * EDGE + 40
    q[a:b, 4] = q[a, 4]
    path = write_csv(tmp_path / "freeze.csv", replace(log, position=q))
    analysis = Analysis(Settings())
    streamed, whole = analysis.read(str(path), stream=True), analysis.read(str(path))
    from tdofdi_cli.logs.stream import StreamedLog

    assert isinstance(streamed, StreamedLog) and not isinstance(whole, StreamedLog)
    for j, k, stop in ((4, a, log.samples - 1), (4, a + 3, b - 1), (4, a, b), (1, a, b), (4, 7, 9)):
        assert streamed.first_change(j, k, stop) == whole.first_change(j, k, stop)
    assert whole.first_change(4, a, log.samples - 1) == b
    assert whole.first_change(4, a + 3, b - 1) is None
    assert np.array_equal(streamed.materialize().position, whole.position)


def test_events_gathered_block_by_block_are_the_events_of_the_whole_log() -> None:
    """Crossings split at random block edges, on irregular instants, some events spanning
    many blocks (one from the first row to the last): the same [first, last] pairs as of
    all the rows at once."""
    from tdofdi_cli.channels import add_events, find_events

    rng = np.random.default_rng(3)
    for draw in range(40):
        N = int(rng.integers(50, 3000))
        time = np.cumsum(rng.uniform(0.5e-3, 3e-3, N))
        over = np.zeros(N, dtype=bool)
        for _ in range(int(rng.integers(0, 12))):
            a = int(rng.integers(0, N))
            over[a : a + int(rng.integers(1, N // 2 + 2))] = rng.random() < 0.9
        over |= rng.random(N) < 0.01
        if draw == 0:
            over[:] = True
        quiet = float(rng.choice([2e-3, 0.05, 0.3]))
        edges = np.unique(np.r_[0, np.sort(rng.integers(0, N, int(rng.integers(0, 30)))), N])
        events: list[tuple[int, int]] = []
        for a, b in zip(edges[:-1], edges[1:]):
            add_events(events, np.flatnonzero(over[a:b]) + a, time, quiet)
        assert events == find_events(over, time, quiet)
