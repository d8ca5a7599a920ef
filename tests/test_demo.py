"""``tdofdi demo``: the whole job, once (about 15 s), and its folder rules."""

from __future__ import annotations

import glob
import json
import os
import shlex
from pathlib import Path

import pytest

from tdofdi_cli.demo import TESTS, planned_files, prepare_folder
from tdofdi_cli.errors import BadOptions

from .helpers import run


def test_demo_runs_and_finds_the_injected_faults(tmp_path):
    out = tmp_path / "demo"
    result = run("demo", "--out", str(out))
    assert result.exit_code == 0, result.stderr
    reports = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["log"] for r in reports] == [r.log for r in TESTS]
    assert [r["status"] for r in reports] == ["healthy", "fault", "fault"]
    # one fault each: the drifting reading's torque effects are its consequences
    assert [(f["joint"], f["type"]) for r in reports for f in r["faults"]] == [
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
    config, log = str(out / "tdofdi.toml"), str(out / "logs/healthy.mcap")
    again = run("detect", "--config", config, log, catch_exceptions=True)
    assert again.exit_code == 0, again.stdout + again.stderr
    tour_commands_run_as_written(out)
    # a second run into the same folder needs --force
    result = run("demo", "--out", str(out))
    assert result.exit_code == 2 and "--force" in result.stderr


def tour_commands() -> list[str]:
    """The ``tdofdi`` command lines of the README's tour (its sh blocks), in order."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    tour = text.split("## A short tour", 1)[1].split("### In pipelines", 1)[0]
    lines = []
    for block in tour.split("```sh\n")[1:]:
        body = block.split("```", 1)[0].replace("\\\n", " ")
        lines += [x.strip() for x in body.splitlines() if x.strip().startswith("tdofdi ")]
    return lines


def tour_commands_run_as_written(folder: Path) -> None:
    """Each tour command in the demo folder, as a shell would run it (globs expanded, quotes
    removed, ``> FILE`` written): it exits 0, or 1 for a detect that finds the demo's faults,
    and never 2."""
    commands = tour_commands()
    assert commands and commands[0].startswith("tdofdi calibrate logs/calibration-*.mcap")
    here = os.getcwd()
    os.chdir(folder)
    try:
        for line in commands:
            words, target = [], None
            parts = shlex.split(line)[1:]
            if ">" in parts:  # stdout to a file
                target = parts[parts.index(">") + 1]
                parts = parts[: parts.index(">")]
            for w in parts:
                words += sorted(glob.glob(w)) if any(c in w for c in "*?[") else [w]
            result = run(*words)
            allowed = (0, 1) if words[0] == "detect" else (0,)
            assert result.exit_code in allowed, (line, result.stdout, result.stderr)
            if target is not None:
                Path(target).write_text(result.stdout)
    finally:
        os.chdir(here)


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
