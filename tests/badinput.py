"""Bad inputs, generated at test time: nothing here is checked-in data.

:func:`base_logs` writes a few small good logs (CSV, MCAP, ROS 2 bag folder) and thresholds
calibrated on them; :func:`corpus` derives every bad variant the corpus test runs each
command over (truncations, appended and inserted garbage, header defects, non-finite and
implausible values, foreign files, folders).
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .conftest import closed_loop_log, write_csv
from .helpers import run


def digest(path: Path) -> str:
    """The bytes of a file, or of every file of a folder, as one hash."""
    h = hashlib.sha256()
    if path.is_dir():
        for p in sorted(path.rglob("*")):
            if p.is_file():
                h.update(p.name.encode() + p.read_bytes())
    elif path.exists() or path.is_symlink():
        h.update(path.read_bytes())
    return h.hexdigest()


def base_logs(folder: Path) -> dict[str, Path]:
    """healthy1.csv, healthy2.csv, healthy.mcap, bag/ (ROS 2, sqlite3), thresholds.json."""
    from tdofdi_cli.writers import write_log

    folder.mkdir(parents=True, exist_ok=True)
    a = closed_loop_log(duration=0.6, seed=0, scale=0.3)
    b = closed_loop_log(duration=0.6, seed=1, scale=0.25)
    out = {
        "csv": write_csv(folder / "healthy1.csv", a),
        "csv2": write_csv(folder / "healthy2.csv", b),
    }
    write_log(a, folder / "healthy.mcap", start_time=1.7e9)
    write_log(b, folder / "bag", "rosbag2-sqlite3", start_time=1.7e9)
    out["mcap"] = folder / "healthy.mcap"
    out["bag"] = folder / "bag"
    th = folder / "thresholds.json"
    res = run("calibrate", str(out["csv"]), str(out["csv2"]), "-o", str(th))
    assert res.exit_code == 0, res.output
    out["thresholds"] = th
    return out


def _cut(data: bytes, frac: float) -> bytes:
    return data[: int(len(data) * frac)]


def _noise(n: int, seed: int = 0) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def _csv_edit(text: str, edit: Callable[[list[list[str]]], None]) -> str:
    rows = [line.split(",") for line in text.splitlines()]
    edit(rows)
    return "\n".join(",".join(r) for r in rows) + "\n"


def _set(row: int, col: int, value: str) -> Callable[[list[list[str]]], None]:
    def edit(rows: list[list[str]]) -> None:
        rows[row][col] = value

    return edit


def _every(col: int, value: str) -> Callable[[list[list[str]]], None]:
    def edit(rows: list[list[str]]) -> None:
        for r in rows[1:]:
            r[col] = value

    return edit


def corpus(base: dict[str, Path], folder: Path) -> list[Path]:
    """The bad-input corpus: files and folders written into ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    csv_bytes = base["csv"].read_bytes()
    csv_text = csv_bytes.decode()
    mcap = base["mcap"].read_bytes()
    made: dict[str, bytes] = {}
    for frac in (0.0005, 0.01, 0.1, 0.5, 0.9, 0.99, 0.999):
        made[f"mcap-cut-{frac}.mcap"] = _cut(mcap, frac)
        made[f"csv-cut-{frac}.csv"] = _cut(csv_bytes, frac)
    made["mcap-appended.mcap"] = mcap + _noise(1000)
    made["mcap-appended-magic.mcap"] = mcap + mcap[:4000]
    mid = len(mcap) // 2
    made["mcap-noise-middle.mcap"] = mcap[:mid] + _noise(3000, 1) + mcap[mid + 3000 :]
    made["mcap-zeroed-middle.mcap"] = mcap[:mid] + bytes(3000) + mcap[mid + 3000 :]
    made["mcap-magic-only.mcap"] = mcap[:8]
    made["mcap-as-csv.csv"] = mcap
    made["csv-as-mcap.mcap"] = csv_bytes
    made["empty.csv"] = b""
    made["empty.mcap"] = b""
    made["blank-lines.csv"] = b"\n\n\n"
    made["noise.bin"] = _noise(20000, 2)
    made["noise-text.csv"] = bytes(c for c in _noise(20000, 3) if 32 <= c < 127)
    made["zip.csv"] = b"PK\x03\x04" + _noise(500, 4)
    made["sqlite-header.db3"] = b"SQLite format 3\x00" + _noise(3000, 5)
    made["rosbag-header.bag"] = b"#ROSBAG V2.0\n" + _noise(3000, 6)
    made["comment-first.csv"] = ("# recorded by the cell controller\n" + csv_text).encode()
    made["comments-and-blanks.csv"] = ("\n# a\n\n# b\n" + csv_text).encode()
    made["bom.csv"] = b"\xef\xbb\xbf" + csv_bytes
    header, _, body = csv_text.partition("\n")
    quoted = ",".join(f'"{c}"' for c in header.split(","))
    made["quoted-header.csv"] = (quoted + "\n" + body).encode()
    made["header-only.csv"] = (header + "\n").encode()
    made["one-row.csv"] = "\n".join(csv_text.splitlines()[:2]).encode() + b"\n"
    made["three-rows.csv"] = "\n".join(csv_text.splitlines()[:4]).encode() + b"\n"
    made["duplicated-column.csv"] = csv_text.replace("tau.joint1", "pos.joint1", 1).encode()
    made["renamed-joints.csv"] = csv_text.replace("joint", "axis").encode()
    made["semicolons.csv"] = csv_text.replace(",", ";").encode()
    made["tabs-and-commas.csv"] = csv_text.replace(",", "\t", 3).encode()
    made["crlf.csv"] = csv_text.replace("\n", "\r\n").encode()
    made["long-header.csv"] = ("time," + "x" * 70000 + "\n1,2\n").encode()
    made["latin1.csv"] = ("time,pos.jöint1\n1,2\n").encode("latin-1")
    made["nul-bytes.csv"] = csv_bytes[:500] + b"\x00" * 50 + csv_bytes[550:]
    for name, edit in {
        "nan-cell": _set(50, 2, "nan"),
        "inf-cell": _set(50, 2, "inf"),
        "minus-inf-torque": _set(50, 8, "-inf"),
        "huge-cell": _set(50, 2, "1e300"),
        "huge-column": _every(2, "1e300"),
        "inf-column": _every(2, "inf"),
        "nan-column": _every(2, "nan"),
        "text-cell": _set(50, 2, "abc"),
        "empty-cell": _set(50, 2, ""),
        "time-nan": _set(50, 0, "nan"),
        "time-inf": _set(50, 0, "inf"),
        "time-constant": _every(0, "1.0"),
        "time-huge": _every(0, "1e300"),
        "short-row": lambda rows: rows[40].__delitem__(slice(3, None)),
        "long-row": lambda rows: rows[40].extend(["1", "2", "3"]),
    }.items():
        made[f"{name}.csv"] = _csv_edit(csv_text, edit).encode()
    lines = csv_text.splitlines()
    made["time-backwards.csv"] = "\n".join([lines[0], *reversed(lines[1:])]).encode() + b"\n"
    paths = []
    for name, data in made.items():
        p = folder / name
        p.write_bytes(data)
        paths.append(p)
    # folders: an empty one, a bag whose metadata is damaged, a bag without its storage file
    empty = folder / "empty-folder"
    empty.mkdir()
    paths.append(empty)
    for name, damage in (("bag-bad-metadata", "metadata"), ("bag-no-storage", "storage")):
        d = folder / name
        d.mkdir()
        for f in base["bag"].iterdir():
            if damage == "storage" and f.suffix == ".db3":
                continue
            data = f.read_bytes()
            if damage == "metadata" and f.name == "metadata.yaml":
                data = data[: len(data) // 3] + b"\n  - [broken\n"
            (d / f.name).write_bytes(data)
        paths.append(d)
    cut_bag = folder / "bag-cut-db3"
    cut_bag.mkdir()
    for f in base["bag"].iterdir():
        data = f.read_bytes()
        (cut_bag / f.name).write_bytes(_cut(data, 0.5) if f.suffix == ".db3" else data)
    paths.append(cut_bag)
    return paths


def one_line_or_none(stderr: str) -> list[str]:
    """The error lines of stderr (each ``tdofdi: error: ...``)."""
    return [ln for ln in stderr.splitlines() if ln.startswith("tdofdi: error:")]


def snapshot(paths: list[Path]) -> dict[Path, str]:
    return {p: digest(p) for p in paths}


def changed(before: dict[Path, str]) -> list[Path]:
    return [p for p, h in before.items() if digest(p) != h]


def sizes(paths: list[Path]) -> int:
    return sum(os.path.getsize(p) for p in paths if p.is_file())
