"""``tdofdi demo``: the whole job, once (about 15 s), and its folder rules."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from tdofdi_cli.cli.main import cli
from tdofdi_cli.demo import TESTS, planned_files, prepare_folder
from tdofdi_cli.errors import BadOptions


def run(*args):
    return CliRunner().invoke(cli, list(args), catch_exceptions=False)


def test_demo_runs_and_finds_the_injected_faults(tmp_path):
    out = tmp_path / "demo"
    result = run("demo", "--out", str(out))
    assert result.exit_code == 0, result.stderr
    reports = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in reports] == [r.log for r in TESTS]
    assert [r["status"] for r in reports] == ["healthy", "fault", "fault"]
    assert [(f["joint"], f["type"]) for r in reports for f in r["faults"][:1]] == [
        ("joint5", "sensor"),
        ("joint5", "actuator"),
    ]
    assert f"demo folder: {out}" in result.stderr
    for rel in planned_files():
        assert (out / rel).is_file(), rel
    for r in TESTS:
        png = (out / "figures" / f"{r.name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 50_000
    # the folder's tdofdi.toml works: detect there, with the demo's thresholds
    again = CliRunner().invoke(
        cli, ["detect", "--config", str(out / "tdofdi.toml"), str(out / "logs/healthy.mcap")]
    )
    assert again.exit_code == 0, again.stdout + again.stderr
    # a second run into the same folder needs --force
    result = run("demo", "--out", str(out))
    assert result.exit_code == 2 and "--force" in result.stderr


def test_folder_rules(tmp_path):
    prepare_folder(tmp_path / "new" / "deep", force=False)  # created
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    with pytest.raises(BadOptions, match="not empty"):
        prepare_folder(busy, force=False)
    prepare_folder(busy, force=True)  # no name clash: fine, notes.txt untouched
    assert (busy / "notes.txt").read_text() == "mine"
    user = tmp_path / "user"
    user.mkdir()
    (user / "thresholds.json").write_text("{}")
    with pytest.raises(BadOptions, match="not written by tdofdi demo"):
        prepare_folder(user, force=True)
    assert (user / "thresholds.json").read_text() == "{}"
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(BadOptions, match="not a folder"):
        prepare_folder(afile, force=True)


def test_a_wrong_verdict_is_reported():
    from tdofdi_cli.demo import check

    healthy, drift, _ = TESTS
    fault = {"joint": "joint5", "type": "sensor", "onset_offset": 2.001}
    assert check(drift, {"status": "fault", "faults": [fault]})[0]
    ok, line = check(drift, {"status": "fault", "faults": [{**fault, "type": "actuator"}]})
    assert not ok and "found actuator fault on joint5" in line
    assert not check(drift, {"status": "fault", "faults": [{**fault, "onset_offset": 2.5}]})[0]
    assert not check(drift, {"status": "healthy", "faults": []})[0]
    assert check(healthy, {"status": "healthy", "faults": []})[0]
    assert not check(healthy, {"status": "fault", "faults": [fault]})[0]
