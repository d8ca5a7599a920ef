"""``tdofdi detect|calibrate --scheduler ADDRESS``: the local path's reports and thresholds
from a Dask cluster (a scheduler and two workers started in-process with distributed's
LocalCluster)."""

from __future__ import annotations

import json
from pathlib import Path

import distributed
import pytest

from tdofdi_cli import cluster as cluster_module

from .conftest import closed_loop_log, write_csv
from .helpers import run


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    # Worker processes (as on a real cluster: tasks and results are pickled), started in
    # their own folder: the command's relative paths must not depend on a worker's.
    elsewhere = tmp_path_factory.mktemp("workers")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(elsewhere)
        c = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        )
    with c:
        yield c


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("cluster")
    cal = [write_csv(d / f"cal{s}.csv", closed_loop_log(duration=0.6, seed=s)) for s in (0, 1)]
    th = d / "thresholds.json"
    assert run("-q", "calibrate", *map(str, cal), "-o", str(th)).exit_code == 0
    (d / "damaged.csv").write_text("time,pos.joint1\n0.0,zero\n")
    logs = [
        write_csv(d / "sensor.csv", closed_loop_log(duration=0.6, seed=5, sensor=(4, 2e-4, 300))),
        d / "missing.csv",  # unreadable: an error report, in its place
        write_csv(d / "healthy.csv", closed_loop_log(duration=0.6, seed=5, scale=0.28)),
        d / "damaged.csv",
        write_csv(d / "healthy2.csv", closed_loop_log(duration=0.6, seed=6, scale=0.25)),
    ]
    return str(th), [str(p) for p in logs], d


def test_a_cluster_gives_the_local_reports_in_input_order(sweep, cluster, monkeypatch):
    th, logs, d = sweep
    monkeypatch.chdir(d)  # logs and outputs named relative to the command's folder
    names = [Path(p).name for p in logs]
    out = {}
    for where in ("local", "dask"):
        opts = ["--scheduler", cluster.scheduler_address] if where == "dask" else []
        res_out = f"{{stem}}.{where}.res.csv"
        result = run("detect", "--thresholds", th, *opts, "--residuals-out", res_out, *names)
        assert result.exit_code == 2, result.stderr  # the unreadable logs; the others reported
        out[where] = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in out["dask"]] == names
    assert out["dask"] == out["local"]
    assert [r["status"] for r in out["dask"]] == ["fault", "error", "healthy", "error", "healthy"]
    for stem in ("sensor", "healthy", "healthy2"):  # written by the workers
        local = (d / f"{stem}.local.res.csv").read_text()
        assert local and (d / f"{stem}.dask.res.csv").read_text() == local


def test_the_scheduler_from_the_environment_and_the_settings_file(sweep, cluster, monkeypatch):
    th, logs, d = sweep
    seen = []
    real = cluster_module.run_on_cluster

    def spy(address, *args):
        seen.append(address)
        return real(address, *args)

    monkeypatch.setattr(cluster_module, "run_on_cluster", spy)
    env = {"TDOFDI_SCHEDULER": cluster.scheduler_address}
    result = run("detect", "--thresholds", th, "--format", "json", logs[2], env=env)
    assert result.exit_code == 0, result.output
    assert [r["status"] for r in json.loads(result.stdout)] == ["healthy"]
    config = d / "cluster.toml"
    config.write_text(f'scheduler = "{cluster.scheduler_address}"\n')
    result = run("detect", "--config", str(config), "--thresholds", th, logs[2])
    assert result.exit_code == 0, result.output
    assert seen == [cluster.scheduler_address] * 2


def test_calibrate_on_a_cluster_gives_the_local_thresholds(sweep, cluster, monkeypatch):
    _, logs, d = sweep
    monkeypatch.chdir(d)
    healthy = ["healthy.csv", "healthy2.csv"]
    out = {}
    for where in ("local", "dask"):
        opts = ["--scheduler", cluster.scheduler_address] if where == "dask" else []
        target = d / f"th.{where}.json"
        result = run("-q", "calibrate", *opts, *healthy, "-o", str(target))
        assert result.exit_code == 0, result.output
        out[where] = json.loads(target.read_text())
        del out[where]["created"]
    assert out["dask"] == out["local"]
    assert [x["log"] for x in out["dask"]["leave_one_out"]] == healthy


def test_calibrate_on_a_cluster_stops_at_an_unreadable_log_as_locally(sweep, cluster):
    _, logs, d = sweep
    for opts in ([], ["--scheduler", cluster.scheduler_address]):
        result = run(
            "calibrate", *opts, logs[2], logs[1], "-o", str(d / "none.json"), catch_exceptions=True
        )
        assert result.exit_code == 2
        assert f"{logs[1]}: no such file" in result.stderr
        assert not (d / "none.json").exists()


def test_an_unreachable_scheduler_is_one_line_and_exit_2(sweep, monkeypatch):
    th, logs, _ = sweep
    monkeypatch.setattr("tdofdi_cli.cluster.CONNECT_TIMEOUT", 1.0)
    args = ["detect", "--thresholds", th, "--scheduler", "tcp://127.0.0.1:1", logs[2]]
    result = run(*args, catch_exceptions=True)
    assert result.exit_code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:1" in result.stderr
    assert "Traceback" not in result.output


def test_workers_read_logs_named_by_url(sweep, cluster):
    """A log named by URL is read by the worker that runs its task (here file:// URLs, which
    every worker of this machine can open; an object store's s3:// goes the same way)."""
    th, logs, d = sweep
    urls = [Path(p).absolute().as_uri() for p in logs]
    out = {}
    for where in ("local", "dask"):
        opts = ["--scheduler", cluster.scheduler_address] if where == "dask" else []
        result = run("detect", "--thresholds", th, *opts, "--format", "jsonl", *urls)
        assert result.exit_code == 2, result.stderr
        out[where] = [json.loads(line) for line in result.stdout.splitlines()]
    assert out["dask"] == out["local"]
    assert [r["log"] for r in out["dask"]] == urls
    assert [r["status"] for r in out["dask"]] == ["fault", "error", "healthy", "error", "healthy"]
