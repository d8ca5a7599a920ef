"""The limits of what a command reads, writes and survives: devices and FIFOs where a small
file is expected, files over the size limit, fields out of range, names past the
filesystem's, signals. Each is one line naming the cause, no traceback, no internal error,
and the inputs' bytes unchanged."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest

from tests.conftest import assert_one_line_error
from tests.helpers import repeated_log, run


@pytest.fixture
def deadline():
    """A command that waits on a FIFO fails the test at 60 s instead of hanging it."""

    def expired(signum, frame):
        raise TimeoutError("the command hung")

    old = signal.signal(signal.SIGALRM, expired)
    signal.alarm(60)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


# -- devices and FIFOs where a small file is expected --------------------------------------------


@pytest.fixture(params=["device", "device-link", "fifo"])
def not_a_file(request, tmp_path) -> tuple[str, str]:
    """A path that is no regular file, and what the error calls it."""
    if request.param == "device":
        return "/dev/zero", "it is a device"
    if request.param == "device-link":
        link = tmp_path / "zero.json"
        link.symlink_to("/dev/zero")
        return str(link), "it is a device"
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # no writer: an open for reading would wait for ever
    return str(fifo), "it is a FIFO"


def _thresholds_naming(thresholds: str, urdf: str, folder: Path) -> str:
    data = json.loads(Path(thresholds).read_text())
    data["config"]["model"]["urdf"] = urdf
    path = folder / "names-urdf.json"
    path.write_text(json.dumps(data))
    return str(path)


@pytest.mark.parametrize(
    "where", ["--thresholds", "--urdf", "--config", "thresholds' urdf", "settings' urdf"]
)
def test_a_device_or_fifo_as_a_small_file_is_refused_by_what_it_is(
    where, not_a_file, logs, thresholds, tmp_path, deadline
):
    target, said = not_a_file
    batch = [logs["validation"], logs["sensor"]]
    before = [Path(p).read_bytes() for p in batch]
    if where == "--thresholds":
        args, what = ["--thresholds", target], "thresholds file"
    elif where == "--urdf":
        args, what = ["--thresholds", thresholds, "--urdf", target], "URDF"
    elif where == "--config":
        args, what = ["--thresholds", thresholds, "--config", target], "settings file"
    elif where == "thresholds' urdf":
        args, what = ["--thresholds", _thresholds_naming(thresholds, target, tmp_path)], "URDF"
    else:
        config = tmp_path / "tdofdi.toml"
        config.write_text(f'urdf = "{target}"\n')
        args, what = ["--thresholds", thresholds, "--config", str(config)], "URDF"
    out = run("detect", *args, *batch)
    assert_one_line_error(out, f"cannot read {what} {target}: {said}")
    assert "does not exist" not in out.stderr
    assert [Path(p).read_bytes() for p in batch] == before


@pytest.mark.parametrize("command", ["calibrate", "residuals", "plot"])
def test_every_command_refuses_a_fifo_as_its_urdf(command, logs, tmp_path, deadline):
    fifo = tmp_path / "robot.urdf"
    os.mkfifo(fifo)
    out_file = tmp_path / ("out.png" if command == "plot" else "out")
    out = run(command, "--urdf", str(fifo), logs["healthy0"], "-o", str(out_file))
    assert_one_line_error(out, f"URDF {fifo}: it is a FIFO")
    assert not out_file.exists()


def test_a_dangling_link_as_the_settings_or_thresholds_file_is_named_so(logs, thresholds, tmp_path):
    link = tmp_path / "gone.toml"
    link.symlink_to(tmp_path / "nowhere.toml")
    out = run("detect", "--thresholds", thresholds, "--config", str(link), logs["validation"])
    assert_one_line_error(out, f"settings file {link}: it is a dangling symbolic link")
    out = run("detect", "--thresholds", str(link), logs["validation"])
    assert_one_line_error(out, f"thresholds file {link}: it is a dangling symbolic link")


def test_a_settings_file_found_by_name_that_is_a_fifo_is_refused(logs, tmp_path, monkeypatch):
    os.mkfifo(tmp_path / "tdofdi.toml")
    monkeypatch.chdir(tmp_path)
    out = run("detect", logs["validation"])
    assert_one_line_error(out, "settings file", "it is a FIFO")


def test_a_history_that_is_a_fifo_is_refused(logs, thresholds, tmp_path, deadline):
    fifo = tmp_path / "history.db"
    os.mkfifo(fifo)
    out = run("detect", "--thresholds", thresholds, "--history", str(fifo), logs["validation"])
    assert_one_line_error(out, f"history {fifo}: it is a FIFO")


def test_small_files_over_the_size_limit_are_refused_by_their_size(
    logs, thresholds, tmp_path, monkeypatch
):
    from tdofdi_cli import files
    from tdofdi_cli.robots import BUILTIN_ROBOTS, builtin_urdf_text

    monkeypatch.setattr(files, "MAX_BYTES", 2**16)
    big = tmp_path / "big.json"
    data = json.loads(Path(thresholds).read_text())
    data["padding"] = "x" * 2**17
    big.write_text(json.dumps(data))
    out = run("detect", "--thresholds", str(big), logs["validation"])
    assert_one_line_error(out, f"thresholds file {big}: it is", "over the 64 KiB limit")
    urdf = tmp_path / "big.urdf"
    urdf.write_text(builtin_urdf_text(BUILTIN_ROBOTS["puma560"]) + " " * 2**17)
    out = run("calibrate", "--urdf", str(urdf), logs["healthy0"], "-o", str(tmp_path / "t.json"))
    assert_one_line_error(out, f"URDF {urdf}: it is", "over the 64 KiB limit")
    config = tmp_path / "big.toml"
    config.write_text("# padding\n" * 2**14)
    out = run("detect", "--thresholds", thresholds, "--config", str(config), logs["validation"])
    assert_one_line_error(out, f"settings file {config}: it is", "over the 64 KiB limit")


def test_logs_may_still_be_fifos(logs, thresholds, tmp_path, deadline):
    import threading

    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    data = Path(logs["validation"]).read_bytes()
    writer = threading.Thread(target=lambda: fifo.write_bytes(data))
    writer.start()
    out = run("-q", "detect", "--thresholds", thresholds, "--format", "jsonl", str(fifo))
    writer.join(30)
    assert out.exit_code == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "healthy"


# -- names past the filesystem's limits ----------------------------------------------------------


def test_an_output_name_past_name_max_is_refused_before_any_work(logs, thresholds, tmp_path):
    import shutil

    long_name = str(tmp_path / ("a" * 300))
    stem_log = str(shutil.copy(logs["validation"], tmp_path / ("b" * 250 + ".csv")))
    batch = [logs["sensor"], stem_log]
    before = [Path(p).read_bytes() for p in batch]
    cases = [
        ["residuals", logs["validation"], "-o", long_name + ".csv"],
        ["detect", "--thresholds", thresholds, logs["validation"], "--residuals-out", long_name],
        # {stem} makes the second log's name 264 bytes
        [
            "detect",
            "--thresholds",
            thresholds,
            *batch,
            "--residuals-out",
            str(tmp_path / "{stem}.residuals.csv"),
        ],  # fmt: skip
        ["detect", "--thresholds", thresholds, *batch, "--plot", str(tmp_path / "{stem}.plot.png")],
        ["calibrate", logs["healthy0"], "-o", long_name + ".json"],
        ["plot", logs["validation"], "-o", long_name + ".png"],
        ["simulate", "-o", long_name + ".csv", "--duration", "0.05"],
        ["simulate", "-o", str(tmp_path / "s.csv"), "--duration", "0.05", "--truth", long_name],
        ["demo", "--out", long_name],
    ]
    for args in cases:
        out = run("-q", *args)
        assert_one_line_error(out, "the file name is too long")
    assert [Path(p).read_bytes() for p in batch] == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(Path(p).name for p in batch[1:])


def test_a_path_past_path_max_is_refused(logs, tmp_path):
    deep = "/".join(["d" * 200] * 25)
    out = run("residuals", logs["validation"], "-o", str(tmp_path / deep))
    assert_one_line_error(out, "the path is too long")


# -- thresholds and settings files with fields out of range -------------------------------------


def _set(path: str, value):
    def edit(data: dict) -> None:
        *parents, last = path.split(".")
        node = data
        for key in parents:
            node = node[key]
        if last.endswith("]"):
            last, index = last[:-1].split("[")
            node[last][int(index)] = value
        else:
            node[last] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "said"),
    [
        (_set("config.sample_time", "fast"), "config.sample_time must be"),
        (_set("config.sample_time", 0), "config.sample_time must be"),
        (_set("config.sample_time", 1e-300), "config.sample_time must be"),
        (_set("config.observer.friction_fit.viscous[0]", 1e308), "friction_fit.viscous[0] must"),
        (_set("config.observer.friction_fit.coulomb", "a"), "friction_fit.coulomb must be"),
        (_set("config.detector.filter_samples", 0), "config.detector.filter_samples must"),
        (_set("config.model.joints", [1, 2]), "config.model.joints[0] must be a string"),
        (_set("margin", "x"), "margin must be"),
        (_set("statistics", [1]), "statistics must be an object"),
        (_set("floor", [1, 2, 3]), "floor must be a list of 30 numbers"),
        ("nested", "JSON nested too deep"),
        ("digits", "a number too long to read"),
    ],
    ids=[
        "fast",
        "zero",
        "tiny",
        "friction",
        "coulomb",
        "filter",
        "joints",
        "margin",
        "stats",
        "floor",
        "nested",
        "digits",
    ],  # fmt: skip
)
def test_a_thresholds_field_out_of_range_is_named(edit, said, logs, thresholds, tmp_path):
    text = Path(thresholds).read_text()
    if edit == "nested":
        text = text.rstrip().rstrip("}") + ', "x": ' + "[" * 100_000 + "]" * 100_000 + "}"
    elif edit == "digits":
        text = text.replace('"margin": 2.0', '"margin": ' + "9" * 5000)
        assert "9" * 5000 in text
    else:
        data = json.loads(text)
        edit(data)
        text = json.dumps(data)
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    batch = [logs["validation"], logs["sensor"]]
    before = [Path(p).read_bytes() for p in batch + [str(bad)]]
    for command in (["detect", *batch], ["inspect", str(bad)], ["residuals", batch[0]]):
        out = run(command[0], "--thresholds", str(bad), *command[1:])
        if command[0] == "inspect":
            out = run(*command)
        assert_one_line_error(out, str(bad), said)
        assert "internal error" not in out.stderr
    assert [Path(p).read_bytes() for p in batch + [str(bad)]] == before


@pytest.mark.parametrize(
    ("text", "said"),
    [
        ("k1 = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deep"),
        ("[detect]\nformat = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deep"),
        ("block_size = " + "9" * 5000 + "\n", "a number too long to read"),
        ("sample_time = 1e-300\n", "'sample_time'"),
    ],
    ids=["arrays", "table", "digits", "sample-time"],
)
def test_a_settings_file_past_the_parsers_limits_is_named(text, said, logs, thresholds, tmp_path):
    config = tmp_path / "tdofdi.toml"
    config.write_text(text)
    out = run("detect", "--thresholds", thresholds, "--config", str(config), logs["validation"])
    assert_one_line_error(out, str(config), said)


def test_sample_times_outside_the_range_are_refused_on_the_command_line(logs):
    for value in ("1e-300", "1e300", "0"):
        out = run("residuals", "--sample-time", value, logs["validation"])
        assert_one_line_error(out, "--sample-time", "from 1e-06 to 60 s")


# -- the machine's limits ------------------------------------------------------------------------


def test_demo_on_a_read_only_filesystem_is_one_line(tmp_path, monkeypatch):
    import errno

    def read_only(self, *args, **kwargs):
        raise OSError(errno.EROFS, "Read-only file system", str(self))

    monkeypatch.setattr(Path, "mkdir", read_only)
    out = run("-q", "demo", "--out", str(tmp_path / "demo"))
    assert_one_line_error(out, f"cannot write the demo into {tmp_path / 'demo'}", "read-only")


def test_demo_in_a_read_only_folder_is_one_line(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        out = run("-q", "demo", "--out", str(folder / "demo"))
    finally:
        folder.chmod(0o755)
    assert_one_line_error(out, "cannot write the demo", "permission denied")


def test_jobs_under_a_low_file_descriptor_limit_report_every_log(logs, thresholds):
    import resource
    import subprocess
    import sys

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_NOFILE, (16, 16))

    batch = [logs["sensor"], logs["validation"], logs["healthy0"]]
    cmd = [sys.executable, "-m", "tdofdi_cli", "detect", "-j", "2", "--format", "jsonl"]
    proc = subprocess.run(
        [*cmd, "--thresholds", thresholds, *batch],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit,
    )
    assert proc.returncode == 1, proc.stderr
    reports = [json.loads(line) for line in proc.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["fault", "healthy", "healthy"]
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr
    assert "ulimit -n" in proc.stderr


@pytest.mark.parametrize("command", [["detect", "--thresholds", "{th}"], ["inspect"]])
def test_a_closed_stdout_is_an_error_not_an_empty_success(command, logs, thresholds):
    import subprocess
    import sys

    args = [a.replace("{th}", thresholds) for a in command]
    proc = subprocess.run(
        [sys.executable, "-m", "tdofdi_cli", *args, logs["validation"]],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        preexec_fn=lambda: os.close(1),  # started with stdout closed (>&-)
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert lines[-1] == "tdofdi: error: cannot write to stdout: it is closed", proc.stderr
    assert "Traceback" not in proc.stderr and "internal error" not in proc.stderr


# -- messages that name the cause ----------------------------------------------------------------


def _rewritten(src: str, folder: Path, name: str, cell) -> str:
    """``src`` with each data cell replaced by ``cell(column name, row index, value)``."""
    lines = Path(src).read_text().splitlines()
    header = lines[0].split(",")
    out = [lines[0]]
    for k, line in enumerate(lines[1:]):
        out.append(",".join(cell(c, k, v) for c, v in zip(header, line.split(","))))
    path = folder / name
    path.write_text("\n".join(out) + "\n")
    return str(path)


def test_a_log_at_another_step_names_both_steps_in_ms(logs, thresholds, tmp_path):
    lines = Path(logs["validation"]).read_text().splitlines()
    five = str(tmp_path / "five.csv")  # every fifth row of a 1 ms log: a 5 ms log
    Path(five).write_text("\n".join([lines[0], *lines[1::5]]) + "\n")
    out = run("-q", "detect", "--thresholds", thresholds, five, logs["validation"])
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["log"] for r in reports] == [five, logs["validation"]]
    said = [w for w in reports[0]["warnings"] if w.startswith("steps of")]
    assert said and "5 ms" in said[0] and "outside the 1 ms of the calibration logs" in said[0]


def test_stamps_all_equal_are_named_so(logs, thresholds, tmp_path):
    same = _rewritten(
        logs["validation"], tmp_path, "same.csv", lambda c, k, v: "1.5" if c == "time" else v
    )
    still = _rewritten(  # and the readings never change either: every row a repeat
        logs["validation"], tmp_path, "still.csv",
        lambda c, k, v: "1.5" if c == "time" else ("0.25" if c.startswith("pos.") else v),
    )  # fmt: skip
    batch = [same, still, logs["validation"]]
    before = [Path(p).read_bytes() for p in batch]
    out = run("-q", "detect", "--thresholds", thresholds, *batch)
    assert out.exit_code == 2
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["error", "error", "healthy"]
    for r in reports[:2]:
        assert "the timestamps are all equal" in r["error"], r["error"]
        assert "usable sample" not in r["error"]
    assert [Path(p).read_bytes() for p in batch] == before


def test_a_still_position_or_a_zero_torque_is_flagged_not_a_silent_verdict(
    logs, thresholds, tmp_path
):
    first: dict[str, str] = {}

    def frozen(c: str, k: int, v: str) -> str:
        if c == "pos.joint3":
            first.setdefault(c, v)
            return first[c]
        return v

    still = _rewritten(logs["validation"], tmp_path, "still3.csv", frozen)
    zero = _rewritten(
        logs["validation"], tmp_path, "zero2.csv", lambda c, k, v: "0" if c == "tau.joint2" else v
    )
    batch = [still, zero, logs["validation"]]
    for block in ([], ["--block-size", "8192"]):
        out = run("-q", "detect", "--thresholds", thresholds, *block, *batch)
        assert_no_internal(out)
        reports = [json.loads(line) for line in out.stdout.splitlines()]
        assert [r["log"] for r in reports] == batch
        assert reports[0]["unobservable"] == [
            {"joint": "joint3", "reading": "position", "why": "never changes over the log"}
        ]
        assert any("position of joint3 never changes" in w for w in reports[0]["warnings"])
        assert reports[1]["unobservable"] == [
            {"joint": "joint2", "reading": "torque", "why": "zero throughout the log"}
        ]
        assert any("torque of joint2 is zero throughout" in w for w in reports[1]["warnings"])
        assert "unobservable" not in reports[2]


def assert_no_internal(out) -> None:
    assert "Traceback" not in out.stderr and "internal error" not in out.stderr + out.stdout


def test_an_unreadable_bag_member_is_named(tmp_path, thresholds, logs):
    folder = tmp_path / "B"
    assert run("-q", "simulate", "-o", str(folder), "--format", "rosbag2-mcap",
               "--duration", "0.5").exit_code == 0  # fmt: skip
    (folder / "B.mcap").unlink()
    os.mkfifo(folder / "B.mcap")
    out = run("-q", "detect", "--thresholds", thresholds, str(folder), logs["validation"])
    reports = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["error", "healthy"]
    assert "B.mcap: it is a FIFO, not a file" in reports[0]["error"]
    assert "missing" not in reports[0]["error"]


@pytest.mark.parametrize("command", ["residuals", "detect", "calibrate", "plot"])
def test_an_output_through_a_dangling_link_is_named_so(command, logs, thresholds, tmp_path):
    link = tmp_path / "out.csv"
    link.symlink_to(tmp_path / "gone" / "out.csv")
    args = {
        "residuals": ["residuals", logs["validation"], "-o", str(link)],
        "detect": ["detect", "--thresholds", thresholds, logs["validation"], "--residuals-out",
                   str(link)],
        "calibrate": ["calibrate", logs["healthy0"], "-o", str(link)],
        "plot": ["plot", logs["validation"], "-o", str(link)],
    }[command]  # fmt: skip
    out = run(*args)
    assert_one_line_error(out, "it is a dangling symbolic link", str(tmp_path / "gone"))
    assert "folder . does not exist" not in out.stderr
    assert os.path.islink(link) and not os.path.exists(link)


# -- temporary files closed, never left to the collector -----------------------------------------


def test_streamed_logs_leave_no_unclosed_file(logs, thresholds, tmp_path, monkeypatch):
    """Logs read as long ones (the size thresholds lowered): a CSV streamed, one whose
    out-of-order stamps make it read whole after its first pass, one with a field no number
    half-way, an MCAP log: no temporary file is left for the collector to close (which
    says "unclosed file" on stderr)."""
    import gc
    import shutil
    import warnings

    from tdofdi_cli.logs import csvlog, topicstream

    fixtures = Path(__file__).resolve().parents[1] / "fixtures"
    lines = Path(logs["validation"]).read_text().splitlines()
    shuffled = tmp_path / "shuffled.csv"
    shuffled.write_text("\n".join([lines[0], lines[2], lines[1], *lines[3:]]) + "\n")
    broken = tmp_path / "broken.csv"
    cells = lines[500].split(",")
    cells[2] = "not-a-number"
    broken.write_text("\n".join([*lines[:500], ",".join(cells), *lines[501:]]) + "\n")
    mcap = str(shutil.copy(fixtures / "healthy_a.mcap", tmp_path / "a.mcap"))
    batch = [logs["validation"], str(shuffled), str(broken), logs["sensor"]]
    monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)
    monkeypatch.setattr(topicstream, "STREAMED_BYTES", 0)
    gc.collect()  # what earlier tests left to the collector is not these commands'
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", ResourceWarning)
        out = run("-q", "detect", "--thresholds", thresholds, *batch)
        reports = [json.loads(line) for line in out.stdout.splitlines()]
        assert [r["log"] for r in reports] == batch
        assert reports[3]["status"] == "fault"
        out = run("-q", "inspect", mcap)
        assert out.exit_code == 0, out.stderr
        out = run("-q", "residuals", mcap, "-o", str(tmp_path / "r.csv"))
        assert out.exit_code == 0, out.stderr
        gc.collect()
    leaks = [str(w.message) for w in seen if issubclass(w.category, ResourceWarning)]
    assert leaks == []
    assert "unclosed" not in out.stderr


# -- signals -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def long_csv(logs, tmp_path_factory) -> Path:
    """A log of 150 s: long enough that a signal finds the command at work."""
    return repeated_log(logs["validation"], 150, tmp_path_factory.mktemp("long") / "long.csv")


@pytest.mark.parametrize(
    ("signame", "moment"),
    [("SIGTERM", "copy"), ("SIGTERM", "output"), ("SIGHUP", "output"), ("SIGINT", "output")],
)
def test_a_signal_cleans_up_as_ctrl_c_does(signame, moment, long_csv, tmp_path):
    """``residuals file://LOG -o OUT`` signalled while it reads its local copy of the URL's
    object (in TMPDIR), or while it writes the temporary output beside OUT: what it made is
    removed, OUT is not written, the exit status is 128 + the signal's number, and stderr
    says which. The command starts with every signal's default disposition, as from a
    terminal: a test runner started by nohup or in the background passes SIGHUP or SIGINT
    on ignored, and the command keeps an ignored signal ignored."""
    import subprocess
    import sys
    import time

    tmpdir, outdir = tmp_path / "tmp", tmp_path / "out"
    tmpdir.mkdir()
    outdir.mkdir()
    before = long_csv.read_bytes()
    cmd = [sys.executable, "-m", "tdofdi_cli", "-q", "residuals", long_csv.as_uri()]
    proc = subprocess.Popen(
        [*cmd, "-o", str(outdir / "r.csv")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "TMPDIR": str(tmpdir)},
        preexec_fn=_default_signals,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        made = tmpdir.glob("tdofdi-url-*") if moment == "copy" else outdir.glob(".tdofdi-*")
        if list(made):
            break
        time.sleep(0.002)
    assert proc.poll() is None, f"the command ended before its {moment} was seen"
    proc.send_signal(getattr(signal, signame))
    out, err = proc.communicate(timeout=120)
    number = getattr(signal, signame)
    assert proc.returncode == 128 + number, err
    said = "interrupted" if signame == "SIGINT" else f"terminated by {signame}"
    assert err.decode().strip().splitlines() == [f"tdofdi: {said}"]
    assert list(tmpdir.iterdir()) == [] and list(outdir.iterdir()) == []
    assert long_csv.read_bytes() == before


def _default_signals() -> None:
    """In the child, before the command: SIGINT and SIGHUP at their default disposition."""
    for s in (signal.SIGINT, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def test_the_handlers_before_a_command_are_back_after_it(logs):
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    assert run("-q", "inspect", logs["validation"]).exit_code == 0
    assert {s: signal.getsignal(s) for s in before} == before


# -- decompression bombs --------------------------------------------------------------------------


def _mcap_with_a_bomb(path: Path, claimed: int) -> Path:
    """An MCAP file of a few KiB whose one zstd chunk holds ``claimed`` bytes of zeros."""
    import struct

    import zstandard

    def record(op: int, body: bytes) -> bytes:
        return struct.pack("<BQ", op, len(body)) + body

    def string(s: str) -> bytes:
        return struct.pack("<I", len(s)) + s.encode()

    z = zstandard.ZstdCompressor().compressobj()
    zeros = bytes(2**20)
    data = b"".join(z.compress(zeros) for _ in range(claimed // 2**20)) + z.flush()
    chunk = struct.pack("<QQQI", 0, 0, claimed, 0) + string("zstd")
    chunk += struct.pack("<Q", len(data)) + data
    body = (
        b"\x89MCAP0\r\n"
        + record(0x01, string("ros2") + string("bomb"))
        + record(0x06, chunk)
        + record(0x0F, struct.pack("<I", 0))
        + record(0x02, struct.pack("<QQI", 0, 0, 0))
        + b"\x89MCAP0\r\n"
    )
    path.write_bytes(body)
    return path


def test_an_mcap_chunk_that_decompresses_to_gigabytes_is_skipped_as_damage(thresholds, tmp_path):
    """A 1 GiB chunk of zeros in a file of a few KiB: one line naming the chunk, in seconds,
    and the command's memory stays that of a small log."""
    import subprocess
    import sys

    bomb = _mcap_with_a_bomb(tmp_path / "bomb.mcap", 2**30)
    assert bomb.stat().st_size < 2**16
    code = (
        "import resource, subprocess, sys\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=120)\n"
        "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
        "sys.stderr.write(p.stderr)\n"
    )
    cmd = [sys.executable, "-m", "tdofdi_cli", "detect", "--thresholds", thresholds, str(bomb)]
    out = subprocess.run([sys.executable, "-c", code, *cmd], capture_output=True, text=True)
    status, peak_kib = map(int, out.stdout.split())
    lines = out.stderr.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert "decompression bomb" in out.stderr, out.stderr
    assert peak_kib < 400 * 1024, peak_kib


@pytest.mark.parametrize("extra", [100_000, 1_000_000])
def test_a_header_of_very_many_columns_is_read_or_refused_by_its_count(extra, thresholds, tmp_path):
    """100 k columns besides the joints' are read (the log's own columns kept); a million
    are refused in one line naming the count, before the parser takes its memory."""
    names = ["time", *(f"{k}.joint{i}" for k in ("pos", "tau") for i in range(1, 7))]
    names += [f"extra{i}" for i in range(extra)]
    path = tmp_path / "wide.csv"
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for k in range(200):
            t = k * 1e-3
            fh.write(",".join([f"{t:.3f}", *(f"{0.1 * t + i:.6f}" for i in range(12))]) + "\n")
    result = run("-q", "detect", "--thresholds", thresholds, str(path))
    if extra > 200_000:
        lines = result.stderr.strip().splitlines()
        assert result.exit_code == 2 and len(lines) == 1, result.stderr
        assert f"{extra + 13} columns" in lines[0] and "Traceback" not in result.stderr
        assert json.loads(result.stdout)["status"] == "error"
    else:
        assert result.exit_code in (0, 1), result.stderr
        assert json.loads(result.stdout)["samples"] == 200


# -- lines longer than any row ---------------------------------------------------------------


@pytest.mark.parametrize("compressed", [False, True], ids=["plain", "gzip"])
@pytest.mark.parametrize("where", ["middle", "end"])
def test_a_line_longer_than_any_row_is_skipped_and_counted(
    compressed, where, logs, thresholds, tmp_path, monkeypatch
):
    """A line over the limit (here 4 KiB; 16 MiB in use) in a long CSV text, as a recorder's
    NUL-filled tail or a binary file's run without line breaks would be, is skipped whole
    without being held: the report is the log's without it, and a warning counts it."""
    import gzip

    from tdofdi_cli.logs import csvlog

    monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)  # every CSV text is a long one
    monkeypatch.setattr(csvlog, "LINE_BYTES", 4096)
    text = Path(logs["actuator"]).read_bytes()
    lines = text.splitlines(keepends=True)
    junk = b"\0" * 5000 + (b"\n" if where == "middle" else b"")
    at = len(lines) // 2 if where == "middle" else len(lines)
    damaged = b"".join(lines[:at]) + junk + b"".join(lines[at:])
    path = tmp_path / ("long.csv.gz" if compressed else "long.csv")
    path.write_bytes(gzip.compress(damaged) if compressed else damaged)
    kept = path.read_bytes()
    result = run("detect", "--thresholds", thresholds, "--format", "json", str(path))
    clean = run("detect", "--thresholds", thresholds, "--format", "json", logs["actuator"])
    assert result.exit_code == clean.exit_code == 1, result.stderr
    assert "1 line over" in result.stderr and "skipped" in result.stderr
    ours, theirs = json.loads(result.stdout)[0], json.loads(clean.stdout)[0]
    assert ours["samples"] == theirs["samples"]
    assert ours["faults"] == theirs["faults"]
    assert path.read_bytes() == kept


def test_the_line_guard_drops_exactly_the_long_lines() -> None:
    """Random line lengths around the limit, random read sizes: the lines within the limit
    (their newline counted), in order, and a count of the others."""
    import io
    import random

    from tdofdi_cli.logs.csvlog import LongLines

    rnd = random.Random(1)
    for _ in range(2000):
        limit, piece = rnd.randint(1, 40), rnd.randint(1, 30)
        sizes = [0, 1, 3, limit - 1, limit, limit + 1, 2 * limit, rnd.randint(0, 100)]
        lines = [b"x" * rnd.choice(sizes) for _ in range(rnd.randint(0, 12))]
        data = b"\n".join(lines) + (b"\n" if rnd.random() < 0.5 else b"")
        parts = data.split(b"\n")
        if parts[-1] == b"":
            parts.pop()
            ends = [b"\n"] * len(parts)
        else:
            ends = [b"\n"] * (len(parts) - 1) + [b""]
        want = [p + e for p, e in zip(parts, ends) if len(p + e) <= limit]
        guard = LongLines(io.BytesIO(data), limit, piece)
        got = io.BufferedReader(guard, rnd.randint(1, 50)).read()
        assert got == b"".join(want)
        assert guard.dropped == len(parts) - len(want)


def test_a_gzip_text_that_expands_like_a_bomb_is_refused_and_the_others_reported(
    logs, thresholds, tmp_path, monkeypatch
):
    """A gzip CSV whose text grows past the limit's ratio of its compressed bytes (here after
    1 MiB; 64 MiB in use) is that log's one-line error, before its text is parsed; the log
    after it in the batch is reported."""
    import gzip

    from tdofdi_cli.logs import csvlog

    monkeypatch.setattr(csvlog, "CHUNKED_BYTES", 0)
    monkeypatch.setattr(csvlog, "EXPANSION_AFTER", 2**20)
    text = Path(logs["healthy0"]).read_bytes() + b"1" * (64 * 2**20) + b"\n"
    bomb = tmp_path / "bomb.csv.gz"
    bomb.write_bytes(gzip.compress(text))
    result = run(
        "detect", "--thresholds", thresholds, "--format", "jsonl", str(bomb), logs["validation"]
    )
    assert result.exit_code == 2, result.stderr
    errors = [line for line in result.stderr.splitlines() if "error" in line]
    assert len(errors) == 1 and "expands more than 256 times" in errors[0], result.stderr
    reports = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["status"] for r in reports] == ["error", "healthy"]
