"""Never damage, never lose: one test per defect class, through the command line.

Where a class is about inputs, the test asserts the input's bytes are unchanged. Logs are
generated here (``badinput.base_logs``), never read from outside the repository.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from .badinput import base_logs, digest
from .conftest import assert_one_line_error
from .helpers import run

TDOFDI = [sys.executable, "-m", "tdofdi_cli"]


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return base_logs(tmp_path_factory.mktemp("base"))


@pytest.fixture
def w(base: dict[str, Path], tmp_path: Path) -> dict[str, Path]:
    """Fresh copies of the base logs in this test's folder (tests may try to damage them)."""
    out = {}
    for k, p in base.items():
        dst = tmp_path / p.name
        if p.is_dir():
            shutil.copytree(p, dst)
        else:
            shutil.copy(p, dst)
        out[k] = dst
    return out


def sh(*args: str, stdin: bytes | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*TDOFDI, *args], input=stdin, capture_output=True, timeout=timeout, check=False
    )


# -- 1. outputs never overwrite inputs ----------------------------------------------------
@pytest.mark.parametrize(
    "case",
    [
        "residuals-same",
        "residuals-dot",
        "residuals-absolute",
        "residuals-parent",
        "residuals-symlink",
        "residuals-hardlink",
        "residuals-mcap",
        "residuals-bag-storage",
        "residuals-bag-metadata",
        "residuals-bag-new-file",
        "residuals-urdf",
        "residuals-settings",
        "plot-log",
        "plot-thresholds",
        "detect-residuals-thresholds",
        "detect-plot-log",
        "detect-stem-log",
        "calibrate-log",
    ],
)
def test_outputs_never_overwrite_inputs(case: str, w: dict[str, Path], monkeypatch) -> None:
    monkeypatch.chdir(w["csv"].parent)
    csv, th, mcap, bag = w["csv"], w["thresholds"], w["mcap"], w["bag"]
    args: list[str]
    victim = csv
    if case == "residuals-same":
        args = ["residuals", csv.name, "-o", csv.name]
    elif case == "residuals-dot":
        args = ["residuals", csv.name, "-o", f"./{csv.name}"]
    elif case == "residuals-absolute":
        args = ["residuals", csv.name, "-o", str(csv.resolve())]
    elif case == "residuals-parent":
        args = ["residuals", csv.name, "-o", f"../{csv.parent.name}/{csv.name}"]
    elif case == "residuals-symlink":
        (csv.parent / "link.csv").symlink_to(csv)
        args = ["residuals", csv.name, "-o", "link.csv"]
    elif case == "residuals-hardlink":
        os.link(csv, csv.parent / "hard.csv")
        args = ["residuals", "hard.csv", "-o", csv.name]
    elif case == "residuals-mcap":
        victim = mcap
        args = ["residuals", mcap.name, "-o", mcap.name]
    elif case in ("residuals-bag-storage", "residuals-bag-metadata", "residuals-bag-new-file"):
        victim = bag
        inner = {
            "residuals-bag-storage": next(bag.glob("*.db3")).name,
            "residuals-bag-metadata": "metadata.yaml",
            "residuals-bag-new-file": "residuals.csv",
        }[case]
        args = ["residuals", str(bag), "-o", str(bag / inner)]
    elif case == "residuals-urdf":
        urdf = csv.parent / "robot.urdf"
        from tdofdi_cli.robots import BUILTIN_ROBOTS, builtin_urdf_text

        urdf.write_text(builtin_urdf_text(BUILTIN_ROBOTS["puma560"]))
        victim = urdf
        args = ["residuals", csv.name, "--urdf", urdf.name, "-o", urdf.name]
    elif case == "residuals-settings":
        toml = csv.parent / "tdofdi.toml"
        toml.write_text('robot = "puma560"\n')
        victim = toml
        args = ["residuals", csv.name, "-o", "tdofdi.toml"]
    elif case == "plot-log":
        args = ["plot", csv.name, "-o", csv.name]
    elif case == "plot-thresholds":
        victim = th
        args = ["plot", csv.name, "--thresholds", th.name, "-o", th.name]
    elif case == "detect-residuals-thresholds":
        victim = th
        args = ["detect", "--thresholds", th.name, csv.name, "--residuals-out", th.name]
    elif case == "detect-plot-log":
        args = ["detect", "--thresholds", th.name, csv.name, "--plot", csv.name]
    elif case == "detect-stem-log":
        args = ["detect", "--thresholds", th.name, csv.name, "--residuals-out", "{stem}.csv"]
    else:
        args = ["calibrate", csv.name, "-o", csv.name, "--force"]
    before = digest(victim)
    res = run(*args)
    assert_one_line_error(res, "not ")
    assert "is one of the logs" in res.stderr or "is the" in res.stderr or "inside" in res.stderr
    assert digest(victim) == before
    assert [p.name for p in csv.parent.iterdir() if p.name.startswith(".tdofdi-")] == []


@pytest.mark.parametrize(
    "args",
    [
        ["detect", "--thresholds", "TH", "LOG", "--residuals-out", "x.png", "--plot", "x.png"],
        ["simulate", "-o", "a.csv", "--truth", "a.csv", "--force", "--duration", "0.1"],
    ],
)
def test_two_outputs_of_one_command_are_two_files(args, w, monkeypatch) -> None:
    monkeypatch.chdir(w["csv"].parent)
    Path("a.csv").write_bytes(w["csv"].read_bytes())
    before = digest(Path("a.csv"))
    args = [str(w["thresholds"]) if a == "TH" else str(w["csv"]) if a == "LOG" else a for a in args]
    res = run(*args)
    assert_one_line_error(res, "same file")
    assert digest(Path("a.csv")) == before and not Path("x.png").exists()


# -- 2. devices, FIFOs and sockets are written into, never replaced -----------------------
def test_fifo_output_is_written_into_not_replaced(w, tmp_path) -> None:
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    res = run("residuals", str(w["csv"]), "-o", str(fifo))
    reader.join(30)
    assert res.exit_code == 0, res.output
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert got and got[0] == run("residuals", str(w["csv"])).stdout.encode()


def test_fifo_without_a_reader_is_an_error_not_a_hang(w, tmp_path) -> None:
    fifo = tmp_path / "out.fifo"
    os.mkfifo(fifo)
    for args in (
        ["residuals", str(w["csv"]), "-o", str(fifo)],
        ["simulate", "-o", str(fifo), "--format", "csv", "--duration", "0.05"],
    ):
        res = run(*args)
        assert_one_line_error(res, str(fifo), "no process is reading it")
        assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_character_device_output_is_not_replaced(w, tmp_path) -> None:
    dev = tmp_path / "null"
    try:
        os.mknod(dev, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a private /dev/null
    except PermissionError:
        pytest.skip("creating a device node needs root")
    for args in (
        ["residuals", str(w["csv"]), "-o", str(dev)],
        ["simulate", "-o", str(dev), "--format", "mcap", "--duration", "0.05"],
        [
            "detect",
            "--thresholds",
            str(w["thresholds"]),
            str(w["csv"]),
            "--residuals-out",
            str(dev),
        ],
    ):
        res = run(*args)
        assert res.exit_code in (0, 1), res.output
        assert stat.S_ISCHR(os.stat(dev).st_mode), args


# -- 3. non-finite values never switch detection off --------------------------------------
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
@pytest.mark.parametrize("where", ["all", "one"])
def test_thresholds_with_non_finite_bounds_are_damaged(bad, where, w, tmp_path) -> None:
    data = json.loads(w["thresholds"].read_text())
    if where == "all":
        data["upper"] = [bad] * len(data["upper"])
    else:
        data["upper"][3] = bad
    th = tmp_path / "bad.json"
    th.write_text(json.dumps(data))
    before = digest(th)
    for args in (
        ["detect", "--thresholds", str(th), str(w["csv"])],
        ["plot", str(w["csv"]), "--thresholds", str(th), "-o", str(tmp_path / "p.png")],
    ):
        assert_one_line_error(run(*args), str(th), "damaged")
    assert digest(th) == before and not (tmp_path / "p.png").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["calibrate", "LOG", "-o", "OUT", "--margin", "nan"],
        ["calibrate", "LOG", "-o", "OUT", "--margin", "inf"],
        ["calibrate", "LOG", "-o", "OUT", "--encoder-resolution", "nan"],
        ["calibrate", "LOG", "-o", "OUT", "--encoder-resolution", "-1"],
        ["calibrate", "LOG", "-o", "OUT", "--sample-time", "nan"],
        ["residuals", "LOG", "-o", "OUT", "--sample-time", "inf"],
        ["simulate", "-o", "OUT", "--start-time", "nan"],
        ["simulate", "-o", "OUT", "--sample-time", "inf"],
    ],
)
def test_non_finite_options_are_refused(args, w, tmp_path) -> None:
    out = tmp_path / "out.csv"
    args = [str(w["csv"]) if a == "LOG" else str(out) if a == "OUT" else a for a in args]
    assert_one_line_error(run(*args))
    assert not out.exists()


def test_non_finite_sample_time_in_the_settings_file_is_refused(w, monkeypatch) -> None:
    monkeypatch.chdir(w["csv"].parent)
    Path("tdofdi.toml").write_text("sample_time = nan\n")
    assert_one_line_error(run("residuals", w["csv"].name), "sample_time")


# -- 4. one bad log never costs the batch ------------------------------------------------
@pytest.mark.parametrize("jobs", ["1", "2"])
def test_one_bad_log_is_that_logs_error_report(jobs, w, tmp_path) -> None:
    text = w["csv"].read_text()
    comment = tmp_path / "comment.csv"
    comment.write_text("# recorded by the cell controller\n" + text)
    broken = tmp_path / "broken.csv"
    broken.write_text(text.replace("tau.joint3", "oops", 1))
    plots = tmp_path / "plots"
    plots.mkdir()
    (plots / "healthy2.png").mkdir()  # this log's --plot cannot be written
    logs = [str(comment), str(broken), str(w["csv2"]), str(w["mcap"])]
    before = {p: digest(Path(p)) for p in logs}
    res = run(
        "detect",
        "-j",
        jobs,
        "--thresholds",
        str(w["thresholds"]),
        *logs,
        "--plot",
        str(plots / "{stem}.png"),
        "--format",
        "jsonl",
    )
    assert res.exit_code == 2
    reports = [json.loads(line) for line in res.stdout.splitlines()]
    assert [r["log"] for r in reports] == logs
    status = [r["status"] for r in reports]
    assert status[0] != "error" and status[3] != "error"  # a # comment line is read
    assert status[1] == "error" and "tau.joint3" in reports[1]["error"]
    assert status[2] == "error" and "healthy2.png" in reports[2]["error"]
    assert "internal error" not in res.output
    assert (plots / "comment.png").is_file() and (plots / "healthy.png").is_file()
    assert {p: digest(Path(p)) for p in logs} == before


def test_reports_stream_and_an_interrupt_keeps_the_lines_done(w, tmp_path) -> None:
    # The second log is a FIFO nobody writes into yet: the first log's report must be on
    # stdout while the command still waits for it; Ctrl-C then keeps that line.
    fifo = tmp_path / "later.csv"
    os.mkfifo(fifo)
    writer = os.open(fifo, os.O_RDWR)  # a writer that writes nothing: the reader waits
    proc = subprocess.Popen(
        [
            *TDOFDI,
            "detect",
            "--thresholds",
            str(w["thresholds"]),
            str(w["csv2"]),
            str(fifo),
            "--format",
            "jsonl",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        # Ctrl-C as on a terminal: a test run started in the background (a CI job, `&`) has
        # SIGINT ignored, and an ignored signal stays ignored across exec.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stdout is not None
    first = proc.stdout.readline()
    assert json.loads(first)["log"] == str(w["csv2"])
    assert proc.poll() is None  # still waiting for the second log
    proc.send_signal(signal.SIGINT)
    rest, err = proc.communicate(timeout=60)
    os.close(writer)
    assert proc.returncode == 130 and rest == b""
    assert b"Traceback" not in err


# -- 5. a truncated MCAP keeps what its stream holds -------------------------------------
def _stream_messages(path: Path) -> int:
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    n = 0
    with open(path, "rb") as fh:
        try:
            for r in StreamReader(fh, skip_magic=False).records:
                n += isinstance(r, Message)
        except Exception:  # the reader stops at the cut
            pass
    return n


@pytest.mark.parametrize("frac", [0.9, 0.97, 0.99, 0.999])
def test_truncated_mcap_reads_every_message_the_stream_holds(frac, w, tmp_path) -> None:
    data = w["mcap"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * frac)])
    before = digest(cut)
    res = run("inspect", str(cut), "--format", "json")
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout)
    assert rep["usable"] and rep["damage"]["damaged"]
    assert rep["damage"]["messages_read"] == _stream_messages(cut)
    det = run("detect", "--thresholds", str(w["thresholds"]), str(cut), "--format", "jsonl")
    assert det.exit_code in (0, 1), det.output
    assert json.loads(det.stdout)["damage"]["damaged"]  # class 10: the report says so
    assert digest(cut) == before


def test_appended_garbage_is_reported_as_such_and_loses_nothing(w, tmp_path) -> None:
    good = run("inspect", str(w["mcap"]), "--format", "json")
    bad = tmp_path / "appended.mcap"
    bad.write_bytes(w["mcap"].read_bytes() + os.urandom(1000))
    res = run("inspect", str(bad), "--format", "json")
    rep, ref = json.loads(res.stdout), json.loads(good.stdout)
    assert rep["samples"] == ref["samples"]
    assert "appended" in rep["damage"]["error"] and "truncated" not in rep["damage"]["error"]
    assert any("nothing lost" in x for x in rep["warnings"])


# -- 6. implausible values ----------------------------------------------------------------
def _edit_cell(src: Path, dst: Path, value: str, rows: slice | int) -> Path:
    lines = src.read_text().splitlines()
    idx = range(len(lines))[1:][rows] if isinstance(rows, slice) else [rows]
    for i in idx if isinstance(idx, range) else idx:
        cells = lines[i].split(",")
        cells[2] = value  # pos.joint2
        lines[i] = ",".join(cells)
    dst.write_text("\n".join(lines) + "\n")
    return dst


def test_implausible_column_is_refused(w, tmp_path) -> None:
    p = _edit_cell(w["csv"], tmp_path / "big.csv", "1e300", slice(None))
    before = digest(p)
    res = run("detect", "--thresholds", str(w["thresholds"]), str(p), "--format", "jsonl")
    assert res.exit_code == 2
    assert "not a plausible position" in json.loads(res.stdout)["error"]
    assert digest(p) == before


@pytest.mark.parametrize("value, word", [("1e300", "beyond"), ("inf", "infinite")])
def test_one_implausible_cell_is_dropped_and_said(value, word, w, tmp_path) -> None:
    p = _edit_cell(w["csv"], tmp_path / "cell.csv", value, 100)
    before = digest(p)
    res = run("detect", "--thresholds", str(w["thresholds"]), str(p), "--format", "table")
    assert res.exit_code in (0, 1), res.output
    assert "implausible values: 1 rows with" in res.stdout and word in res.stdout
    assert "NaN fields" not in res.stdout
    assert max(len(tok) for tok in res.stdout.split()) < 120  # no 300-digit numbers
    assert digest(p) == before


def test_duplicated_column_names_are_refused(w, tmp_path) -> None:
    p = tmp_path / "dup.csv"
    p.write_text(w["csv"].read_text().replace("tau.joint1", "pos.joint1", 1))
    before = digest(p)
    assert_one_line_error(run("residuals", str(p)), "'pos.joint1' appears 2 times")
    assert digest(p) == before


# -- 7. inputs that are not plain files ---------------------------------------------------
def test_fifo_input_with_a_writer_reads_like_the_file(w, tmp_path) -> None:
    fifo = tmp_path / "in.csv"
    os.mkfifo(fifo)
    data = w["csv"].read_bytes()
    writer = threading.Thread(target=lambda: fifo.write_bytes(data))
    writer.start()
    res = run("residuals", str(fifo))
    writer.join(30)
    assert res.exit_code == 0, res.output
    assert res.stdout == run("residuals", str(w["csv"])).stdout


def test_fifo_input_without_a_writer_is_an_error_not_a_hang(w, tmp_path, monkeypatch) -> None:
    from tdofdi_cli.logs import source

    monkeypatch.setattr(source, "FIFO_WAIT_S", 0.3)
    fifo = tmp_path / "in.csv"
    os.mkfifo(fifo)
    assert_one_line_error(run("inspect", str(fifo)), "nothing is writing into this FIFO")


@pytest.mark.parametrize("log", ["csv", "mcap"])
def test_pipes_and_dev_stdin_keep_the_header(log, w) -> None:
    path = w[log]
    ref = sh("residuals", str(path))
    assert ref.returncode == 0, ref.stderr
    piped = subprocess.run(
        ["bash", "-c", f'{sys.executable} -m tdofdi_cli residuals <(cat "{path}")'],
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert piped.returncode == 0, piped.stderr
    assert piped.stdout == ref.stdout
    for name in ("/dev/stdin", "-"):
        res = sh("residuals", name, stdin=path.read_bytes())
        assert res.returncode == 0, res.stderr
        assert res.stdout == ref.stdout


# -- 8. messages instead of internal errors -----------------------------------------------
def test_output_problems_are_messages_naming_the_users_path(w, tmp_path) -> None:
    folder = tmp_path / "folder"
    folder.mkdir()
    assert_one_line_error(run("residuals", str(w["csv"]), "-o", str(folder)), str(folder), "folder")
    long = tmp_path / ("a" * 250 + ".csv")  # legal; a temp name built from it is not
    res = run("residuals", str(w["csv"]), "-o", str(long))
    assert res.exit_code == 0 and long.is_file(), res.output
    res = run("simulate", "-o", str(tmp_path / ("b" * 250 + ".mcap")), "--duration", "0.05")
    assert res.exit_code == 0, res.output
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tdofdi-")]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_names_the_users_path(w, tmp_path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        res = run("residuals", str(w["csv"]), "-o", str(ro / "r.csv"))
        assert_one_line_error(res, str(ro / "r.csv"), "permission denied")
        assert ".tdofdi-" not in res.stderr
    finally:
        ro.chmod(0o755)


def test_stdout_closed_or_full_is_a_message(w) -> None:
    closed = subprocess.run(
        ["bash", "-c", f'{sys.executable} -m tdofdi_cli residuals "{w["csv"]}" >&-'],
        capture_output=True,
        timeout=120,
        check=False,
    )
    assert closed.returncode == 2
    assert closed.stderr.decode().strip() == "tdofdi: error: cannot write to stdout: it is closed"
    if os.path.exists("/dev/full"):
        full = subprocess.run(
            ["bash", "-c", f'{sys.executable} -m tdofdi_cli residuals "{w["csv"]}" >/dev/full'],
            capture_output=True,
            timeout=120,
            check=False,
        )
        assert full.returncode == 2
        assert full.stderr.decode().strip().endswith("no space left on the device")


@pytest.mark.parametrize("content", [b"joints = []\n", bytes(range(256)) * 4])
def test_bad_settings_files_are_one_line(content, w, monkeypatch) -> None:
    monkeypatch.chdir(w["csv"].parent)
    Path("tdofdi.toml").write_bytes(content)
    assert_one_line_error(run("residuals", w["csv"].name), "tdofdi.toml")


# -- 9. wrong or misleading behaviour -----------------------------------------------------
def test_residuals_o_mcap_writes_mcap(w, tmp_path) -> None:
    out = tmp_path / "r.mcap"
    res = run("residuals", str(w["csv"]), "-o", str(out))
    assert res.exit_code == 0, res.output
    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert "/tdofdi/residuals" in topics


@pytest.mark.parametrize("variant", ["bom", "quoted", "comment", "crlf"])
def test_header_variants_read_like_the_plain_file(variant, w, tmp_path) -> None:
    text = w["csv"].read_text()
    header, _, body = text.partition("\n")
    p = tmp_path / f"{variant}.csv"
    if variant == "bom":
        p.write_bytes(b"\xef\xbb\xbf" + text.encode())
    elif variant == "quoted":
        p.write_text(",".join(f'"{c}"' for c in header.split(",")) + "\n" + body)
    elif variant == "comment":
        p.write_text("# exported by the controller\n\n" + text)
    else:
        p.write_bytes(text.replace("\n", "\r\n").encode())
    before = digest(p)
    res = run("residuals", str(p))
    assert res.exit_code == 0, res.output
    assert res.stdout == run("residuals", str(w["csv"])).stdout
    assert digest(p) == before


def test_inspect_agrees_with_residuals_and_exits_0_on_short_logs(w, tmp_path) -> None:
    lines = w["csv"].read_text().splitlines()
    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:3]) + "\n")  # two samples: read, but too few
    res = run("inspect", str(short), "--format", "json")
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout)
    assert not rep["usable"] and "samples" in rep["error"]
    assert run("residuals", str(short)).exit_code == 2
    renamed = tmp_path / "renamed.csv"
    renamed.write_text(w["csv"].read_text().replace("joint", "axis"))
    rep = json.loads(run("inspect", str(renamed), "--format", "json").stdout)
    assert not rep["usable"]  # residuals (default model) cannot use it either
    assert run("residuals", str(renamed)).exit_code == 2
    extra = tmp_path / "extra.csv"
    extra.write_text("\n".join(ln + (",x" if i == 0 else ",1") for i, ln in enumerate(lines)))
    assert json.loads(run("inspect", str(extra), "--format", "json").stdout)["usable"]
    assert run("residuals", str(extra)).exit_code == 0


@pytest.mark.parametrize("what", ["mcap", "bag"])
def test_damaged_topic_logs_lead_with_the_cause(what, w, tmp_path) -> None:
    if what == "mcap":
        p = tmp_path / "head.mcap"
        p.write_bytes(w["mcap"].read_bytes()[:3000])
    else:
        p = tmp_path / "cut-bag"
        shutil.copytree(w["bag"], p)
        db = next(p.glob("*.db3"))
        db.write_bytes(db.read_bytes()[:2000])
    res = run("residuals", str(p))
    assert_one_line_error(res)
    after = res.stderr.split("tdofdi: error: ", 1)[1].removeprefix(f"{p}: ")
    assert after.startswith("file damaged") or after.startswith("damaged"), after
    assert after.index("damaged") < after.find("--position-topic") or "--position" not in after


def test_library_warnings_never_leak(w, tmp_path) -> None:
    # urdfdom's C++ diagnostics on fd 2 are folded into the one error line
    bad = tmp_path / "bad.urdf"
    bad.write_text(
        '<robot name="x"><link name="a"/><joint name="j" type="revolute">'
        '<parent link="a"/><child link="b"/></joint></robot>'
    )
    res = sh("residuals", str(w["csv"]), "--urdf", str(bad))
    lines = res.stderr.decode().strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "limits" in lines[0], lines
    # a log with defects under -q: nothing at all on stderr
    cell = _edit_cell(w["csv"], tmp_path / "cell.csv", "inf", 100)
    quiet = sh("-q", "detect", "--thresholds", str(w["thresholds"]), str(cell))
    assert quiet.returncode in (0, 1) and quiet.stderr == b""


def test_huge_and_binary_input_echoes_are_cut_and_escaped(w, tmp_path) -> None:
    p = tmp_path / "long.csv"
    p.write_text("time," + "x" * 70000 + "\n1,2\n")
    res = run("residuals", str(p))
    assert_one_line_error(res)
    assert len(res.stderr) < 1200
    noise = bytes(b for b in os.urandom(4000) if b not in (0, 10, 13)) + b"\n1,2\n"
    res = sh("residuals", "-", stdin=b"time,pos.joint1," + noise)
    line = res.stderr.decode("utf-8", errors="strict").strip()
    assert res.returncode == 2 and "\n" not in line and line.isprintable() and len(line) < 1200


# -- 10. a salvaged damaged log says so in its report -------------------------------------
def test_damage_field_tells_fault_from_fault_in_a_damaged_log(w, tmp_path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(w["mcap"].read_bytes()[: int(0.95 * w["mcap"].stat().st_size)])
    res = run(
        "detect",
        "--thresholds",
        str(w["thresholds"]),
        str(w["mcap"]),
        str(cut),
        "--format",
        "jsonl",
    )
    intact, damaged = (json.loads(x) for x in res.stdout.splitlines())
    assert "damage" not in intact
    assert damaged["damage"]["damaged"] and damaged["damage"]["error"]
    assert damaged["status"] in ("healthy", "fault")


def test_pipes_with_jobs_are_read_in_process(w) -> None:
    a, b = w["csv"], w["csv2"]
    cmd = (
        f"{sys.executable} -m tdofdi_cli detect -j 2 --thresholds '{w['thresholds']}' "
        f"<(cat '{a}') <(cat '{b}') --format jsonl"
    )
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, timeout=120, check=False)
    reports = [json.loads(x) for x in res.stdout.splitlines()]
    assert [r["status"] != "error" for r in reports] == [True, True], res.stderr
