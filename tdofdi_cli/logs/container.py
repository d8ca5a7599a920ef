"""What a log file says about itself: the facts ``mcap info`` and ``ros2 bag info`` show.

:func:`describe_container` reads only the file's framing (record headers, not message data):
the storage, the format version, the writing library and profile (MCAP), the compression of
the chunks (MCAP, ROS 1) or of the bag (ROS 2), the number of chunks, attachments and
metadata records, the storage files of a ROS 2 bag. A damaged file is described as far as its
framing goes. Message counts, times and rates come from the reading itself (``topics`` and
``container.start_time`` of the inspect report).
"""

from __future__ import annotations

import mmap
import os
import sqlite3
import struct
from collections import Counter
from pathlib import Path
from typing import Any

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_ROS1_MAGIC = b"#ROSBAG V2.0\n"


def _empty(storage: str) -> dict[str, Any]:
    return {
        "storage": storage,
        "version": None,
        "library": None,
        "profile": None,
        "compression": None,
        "chunks": None,
        "attachments": None,
        "metadata_records": None,
        "files": None,
        "ros_distro": None,
        "start_time": None,
        "end_time": None,
        "start_iso": None,
        "end_iso": None,
        "duration": None,
        "messages": None,
        "rows": None,
        "columns": None,
        "column_names": None,
        "layout": None,
        "time_column": None,
        "time_unit": None,
    }


def describe_container(path: str, fmt: str) -> dict[str, Any]:
    """File-level facts of the log at ``path`` of format ``fmt`` (as :func:`.detect.sniff`)."""
    if fmt == "mcap":
        return _mcap(path)
    if fmt == "bag":
        return _bag1(path)
    if fmt == "rosbag2":
        return _rosbag2(path)
    if fmt == "db3":
        return _db3(path)
    out = _empty("csv")
    out["compression"] = "none"
    return out


def _compression(counts: Counter[str]) -> str | None:
    """``zstd``, or ``zstd: 3, none: 1`` when the chunks differ; None without chunks."""
    if not counts:
        return None
    if len(counts) == 1:
        return next(iter(counts))
    return ", ".join(f"{name}: {n}" for name, n in counts.most_common())


def _mcap_string(buf: Any, o: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, o)
    return bytes(buf[o + 4 : o + 4 + n]).decode("utf-8", errors="replace"), o + 4 + n


def _mcap(path: str) -> dict[str, Any]:
    out = _empty("mcap")
    out["version"] = "0"  # the magic's major version, "MCAP0"
    chunks: Counter[str] = Counter()
    attachments = metadata = 0
    with open(path, "rb") as fh:
        if os.path.getsize(path) <= len(_MCAP_MAGIC):
            return out
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            o, end = len(_MCAP_MAGIC), len(buf)
            while o + 9 <= end:
                op, n = struct.unpack_from("<BQ", buf, o)
                body, nxt = o + 9, o + 9 + n
                if nxt > end:
                    break  # cut off: the framing ends here
                if op == 0x01:  # header: profile, library
                    out["profile"], p = _mcap_string(buf, body)
                    out["library"], _ = _mcap_string(buf, p)
                elif op == 0x06:  # chunk: start, end, size, crc, compression, records
                    name, _ = _mcap_string(buf, body + 28)
                    chunks[name or "none"] += 1
                elif op == 0x09:
                    attachments += 1
                elif op == 0x0C:
                    metadata += 1
                elif op in (0x02, 0x0F):  # footer, data end: the summary follows
                    break
                o = nxt
        finally:
            buf.close()
    out["profile"] = out["profile"] or None
    out["library"] = out["library"] or None
    out["chunks"] = sum(chunks.values())
    out["compression"] = _compression(chunks) or "none (no chunks)"
    out["attachments"], out["metadata_records"] = attachments, metadata
    return out


def _bag1(path: str) -> dict[str, Any]:
    from tdofdi_cli.logs.bags import record_fields

    out = _empty("ros1")
    out["version"] = "2.0"
    chunks: Counter[str] = Counter()
    with open(path, "rb") as fh:
        if os.path.getsize(path) <= len(_ROS1_MAGIC):
            return out
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            o, end = len(_ROS1_MAGIC), len(buf)
            while o + 4 <= end:
                (hl,) = struct.unpack_from("<I", buf, o)
                if o + 8 + hl > end:
                    break
                fields = record_fields(bytes(buf[o + 4 : o + 4 + hl]))
                (dl,) = struct.unpack_from("<I", buf, o + 4 + hl)
                if fields.get("op", b"\x00")[:1] == b"\x05":  # chunk
                    chunks[fields.get("compression", b"none").decode("ascii", "replace")] += 1
                o = o + 8 + hl + dl
        finally:
            buf.close()
    out["chunks"] = sum(chunks.values())
    out["compression"] = _compression(chunks) or "none (no chunks)"
    return out


def _rosbag2(path: str) -> dict[str, Any]:
    from tdofdi_cli.logs.bags import bag_metadata, storage_files

    folder = Path(path)
    if folder.name == "metadata.yaml":
        folder = folder.parent
    meta = bag_metadata(folder)
    storage = str(meta.get("storage_identifier") or "sqlite3")
    out = _empty(storage)
    out["version"] = meta.get("version")
    out["ros_distro"] = meta.get("ros_distro")
    named = storage_files(folder, meta) if meta.get("relative_file_paths") else []
    out["files"] = [str(f) for f in (meta.get("relative_file_paths") or [])]
    mode, name = meta.get("compression_mode") or "", meta.get("compression_format") or ""
    out["compression"] = f"{name} ({mode.lower()} mode)" if name and mode else "none"
    present = [f for f in named if f.is_file()]
    if storage == "mcap" and present:
        inner = [_mcap(str(f)) for f in present]
        out["library"] = inner[0]["library"]
        out["profile"] = inner[0]["profile"]
        out["chunks"] = sum(i["chunks"] or 0 for i in inner)
        if out["compression"] == "none":
            out["compression"] = inner[0]["compression"]
    return out


def _db3(path: str) -> dict[str, Any]:
    out = _empty("sqlite3")
    out["compression"] = "none"
    out["files"] = [os.path.basename(path)]
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            row = con.execute("SELECT schema_version, ros_distro FROM schema").fetchone()
            if row:
                out["version"], out["ros_distro"] = row[0], row[1]
        finally:
            con.close()
    except sqlite3.Error:
        pass  # older bags have no schema table; a damaged file is described by the reading
    return out
