"""Every command over a corpus of bad inputs generated here.

For each input and command: no traceback, no "internal error", the documented exit code
(detect 0/1/2, the others 0/2), messages of one bounded printable line each, and every
input's bytes unchanged. Then one ``detect -j 2`` over the whole corpus: each log reported
(in order), the good log among them not costing anything.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest

from .badinput import base_logs, changed, corpus, snapshot
from .helpers import run

EXIT = {"inspect": {0, 2}, "residuals": {0, 2}, "plot": {0, 2}, "calibrate": {0, 2}}
EXIT["detect"] = {0, 1, 2}


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("corpus")
    base = base_logs(root / "base")
    bad = corpus(base, root / "bad")
    out = root / "out"
    out.mkdir()
    return {"base": base, "bad": bad, "out": out}


# Drawing a figure takes seconds: by default plot runs over the inputs it refuses and these
# readable damaged ones; the slow test runs it over every input.
PLOTTED = {"mcap-cut-0.9.mcap", "huge-cell.csv", "inf-cell.csv", "bag-cut-db3"}


def commands(p: Path, th: Path, out: Path, plot: bool = True) -> list[list[str]]:
    s = str(p)
    runs = [
        ["inspect", s],
        ["inspect", s, "--format", "json"],
        ["residuals", s],
        ["residuals", s, "-o", str(out / "r.csv")],
        ["detect", "--thresholds", str(th), s, "--format", "jsonl"],
        ["calibrate", s, "-o", str(out / "t.json"), "--force"],
    ]
    if plot:
        runs.append(["plot", s, "--thresholds", str(th), "-o", str(out / "p.png")])
    return runs


def check(args: list[str], res) -> str | None:
    """What is wrong with one run, or None."""
    text = res.stdout + res.stderr
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        return f"exception {type(res.exception).__name__}: {res.exception}"
    if "Traceback" in text or "internal error" in text:
        return f"traceback or internal error: {text[-300:]}"
    if res.exit_code not in EXIT[args[0]]:
        return f"exit {res.exit_code}"
    for line in res.stderr.splitlines():
        if not line.startswith("tdofdi: ") or len(line) > 1200 or not line.isprintable():
            return f"stderr line not one short tdofdi line: {line[:200]!r}"
    last = res.stderr.strip().splitlines()[-1:] or [""]
    if res.exit_code == 2 and not last[0].startswith("tdofdi: error:"):
        return f"exit 2 without an error line: {res.stderr[-200:]!r}"
    return None


def test_every_command_over_the_corpus(world: dict) -> None:
    over_corpus(world, plot_all=False)


@pytest.mark.slow
def test_every_command_over_the_corpus_plot_included(world: dict) -> None:
    over_corpus(world, plot_all=True)


def over_corpus(world: dict, plot_all: bool) -> None:
    base, bad, out = world["base"], world["bad"], world["out"]
    inputs = [*bad, *base.values()]
    before = snapshot(inputs)
    problems: list[str] = []
    codes: Counter[tuple[str, int]] = Counter()
    readable = set()
    for p in bad:
        for args in commands(p, base["thresholds"], out, plot=False):
            res = run(*args)
            codes[(args[0], res.exit_code)] += 1
            if args[0] == "residuals" and res.exit_code == 0:
                readable.add(p)
            why = check(args, res)
            if why:
                problems.append(f"{args[0]} {p.name}: {why}")
        if not (plot_all or p not in readable or p.name in PLOTTED):
            continue
        for args in commands(p, base["thresholds"], out)[-1:]:
            res = run(*args)
            codes[(args[0], res.exit_code)] += 1
            why = check(args, res)
            if why:
                problems.append(f"{' '.join(args[:1])} {p.name}: {why}")
    assert not problems, "\n".join(problems)
    assert not changed(before), changed(before)
    runs = sum(codes.values())
    print(f"\ncorpus: {len(bad)} inputs, {runs} runs, exit codes {dict(sorted(codes.items()))}")
    assert PLOTTED <= {p.name for p in readable}  # the plotted examples are readable
    # readable damaged files are read, not refused: some of each kind succeed
    assert codes[("residuals", 0)] >= 20 and codes[("inspect", 0)] >= 20


def test_one_detect_over_the_whole_corpus_in_two_jobs(world: dict) -> None:
    base, bad = world["base"], world["bad"]
    logs = [str(base["csv2"]), *map(str, bad), str(base["mcap"])]
    before = snapshot([*bad, *base.values()])
    res = run(
        "detect", "-j", "2", "--thresholds", str(base["thresholds"]), *logs, "--format", "jsonl"
    )
    assert res.exit_code == 2  # some logs are unreadable
    reports = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["log"] for r in reports] == logs
    assert reports[0]["status"] != "error" and reports[-1]["status"] != "error"
    assert not any("internal error" in (r.get("error") or "") for r in reports)
    assert "Traceback" not in res.stderr
    assert not changed(before)
