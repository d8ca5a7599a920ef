"""``tdofdi detect --jobs N``: the same reports, in the same order, as one process."""

from __future__ import annotations

import json

import pytest

from .conftest import closed_loop_log, write_csv
from .helpers import run


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    cal = [write_csv(d / f"cal{s}.csv", closed_loop_log(duration=0.6, seed=s)) for s in (0, 1)]
    th = d / "thresholds.json"
    assert run("-q", "calibrate", *map(str, cal), "-o", str(th)).exit_code == 0
    logs = [
        write_csv(d / "healthy.csv", closed_loop_log(duration=0.6, seed=5, scale=0.28)),
        write_csv(d / "sensor.csv", closed_loop_log(duration=0.6, seed=5, sensor=(4, 2e-4, 300))),
        d / "missing.csv",  # an error report, in its place
        write_csv(d / "healthy2.csv", closed_loop_log(duration=0.6, seed=6, scale=0.25)),
    ]
    return str(th), [str(p) for p in logs], d


def test_jobs_2_gives_the_reports_of_jobs_1_in_input_order(sweep):
    th, logs, d = sweep
    out = {}
    for jobs in ("1", "2"):
        res_out = str(d / f"{{stem}}.j{jobs}.res.csv")
        result = run(
            "detect", "--thresholds", th, "--jobs", jobs, "--residuals-out", res_out, *logs
        )
        assert result.exit_code == 2  # the missing log; the others are still reported
        out[jobs] = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in out["2"]] == logs
    assert out["2"] == out["1"]
    assert [r["status"] for r in out["1"]] == ["healthy", "fault", "error", "healthy"]
    for stem in ("healthy", "sensor", "healthy2"):  # written by the workers
        one = (d / f"{stem}.j1.res.csv").read_text()
        assert one and (d / f"{stem}.j2.res.csv").read_text() == one
