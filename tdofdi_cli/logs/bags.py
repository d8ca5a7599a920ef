"""ROS 1 bags and ROS 2 bags (folders with sqlite3 or mcap storage, or a bare ``.db3``).

- ROS 1: rosbags' ``rosbag1.Reader`` (chunk by chunk); a bag it refuses (no index: a
  recording that was cut off, or damaged bytes) is read by a streaming record parser here
  that stops at the first damaged record.
- ROS 2: ``metadata.yaml`` names the storage and the files (and the message counts, so that
  damage can be stated in messages); sqlite3 files are read with a cursor in insertion order,
  mcap files by :mod:`~tdofdi_cli.logs.mcaplog`.
"""

from __future__ import annotations

import bz2
import os
import shutil
import sqlite3
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tdofdi_cli.errors import BadLog
from tdofdi_cli.logs.mcaplog import bounded_stream, open_mcap, short_error
from tdofdi_cli.logs.topics import Channel, Damage, make_batch

if TYPE_CHECKING:
    import mmap

_ROS1_MAGIC = b"#ROSBAG V2.0\n"


# -- ROS 1 ------------------------------------------------------------------------------------
def open_bag1(path: str, damage: Damage) -> Iterator[tuple[str, Any]]:
    from rosbags.rosbag1 import Reader, ReaderError

    damage.bytes_total += os.path.getsize(path)
    try:
        reader = Reader(path)
        reader.open()
    except ReaderError:
        yield from _bag1_records(path, damage)
        return
    except Exception as err:
        damage.error = short_error(err)
        return
    try:
        cids = {}
        for i, conn in enumerate(reader.connections):
            cids[conn.id] = i
            msgdef = getattr(conn, "msgdef", None)
            text = getattr(msgdef, "data", msgdef)
            yield "channel", (i, Channel(conn.topic, conn.msgtype, "ros1", text))
        damage.expected_messages = reader.message_count
        for conn, ts, data in reader.messages():
            yield "message", (cids[conn.id], ts, data)
        damage.bytes_read = damage.bytes_total
    except Exception as err:
        damage.error = short_error(err)
    finally:
        reader.close()


def record_fields(header: bytes) -> dict[str, bytes]:
    out = {}
    o = 0
    while o + 4 <= len(header):
        (n,) = struct.unpack_from("<I", header, o)
        o += 4
        item = header[o : o + n]
        o += n
        name, _, value = item.partition(b"=")
        out[name.decode("ascii", errors="replace")] = value
    return out


def _records(
    buf: bytes | mmap.mmap, start: int, end: int, partial: bool = False
) -> Iterator[tuple[dict[str, bytes], bytes, int]]:
    """Records of a ROS 1 bag between ``start`` and ``end``. With ``partial``, a record cut
    off at ``end`` is yielded with the data that is there (an uncompressed chunk at the end
    of a truncated bag still holds whole messages) and then ValueError is raised."""
    o = start
    while o < end:
        if o + 4 > end:
            raise ValueError("record header cut off")
        (hl,) = struct.unpack_from("<I", buf, o)
        if o + 4 + hl + 4 > end:
            raise ValueError("record cut off")
        header = bytes(buf[o + 4 : o + 4 + hl])
        (dl,) = struct.unpack_from("<I", buf, o + 4 + hl)
        d0 = o + 8 + hl
        if d0 + dl > end:
            if partial:
                yield record_fields(header), buf[d0:end], -1
            raise ValueError("record data cut off")
        yield record_fields(header), buf[d0 : d0 + dl], d0 + dl
        o = d0 + dl


def _bag1_records(path: str, damage: Damage) -> Iterator[tuple[str, Any]]:
    """A ROS 1 bag without a usable index: every record in file order, up to the damage."""
    import mmap

    with open(path, "rb") as fh:
        if os.path.getsize(path) < len(_ROS1_MAGIC):
            damage.error = "file too short"
            return
        buf = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            yield from _bag1_walk(buf, damage)
        finally:
            buf.close()


def _bag1_walk(buf: bytes | mmap.mmap, damage: Damage) -> Iterator[tuple[str, Any]]:
    import lz4.frame

    seen: set[int] = set()
    damage.error = "no index (the recording was cut off or the file is damaged)"
    try:
        for fields, data, end in _records(buf, len(_ROS1_MAGIC), len(buf), partial=True):
            op = fields.get("op", b"\x00")[:1]
            if op == b"\x05":  # chunk
                comp = fields.get("compression", b"none")
                if end < 0:  # cut off: the whole records at its start (streamed decompression)
                    inner = _partial(comp, bytes(data))
                    try:
                        for f2, d2, _ in _records(inner, 0, len(inner)):
                            yield from _bag1_item(f2, d2, seen)
                    except ValueError:
                        pass
                    damage.bytes_read = len(buf)
                    continue
                if comp == b"none":
                    inner = bytes(data)
                elif comp == b"bz2":
                    inner = bounded_stream(bz2.BZ2Decompressor().decompress, bytes(data))
                elif comp == b"lz4":
                    inner = bounded_stream(lz4.frame.LZ4FrameDecompressor().decompress, bytes(data))
                else:
                    raise ValueError(f"unknown chunk compression {comp!r}")
                for f2, d2, _ in _records(inner, 0, len(inner)):
                    yield from _bag1_item(f2, d2, seen)
                damage.bytes_read = end
            elif end >= 0:
                yield from _bag1_item(fields, data, seen)
                damage.bytes_read = end
    except Exception as err:
        damage.error += f"; stopped at damaged bytes ({short_error(err)})"


def _partial(compression: bytes, data: bytes) -> bytes:
    """As much of a cut-off chunk as decompresses (b"" when nothing does)."""
    import lz4.frame

    try:
        if compression == b"none":
            return data
        if compression == b"bz2":
            return bounded_stream(bz2.BZ2Decompressor().decompress, data)
        if compression == b"lz4":
            return bounded_stream(lz4.frame.LZ4FrameDecompressor().decompress, data)
    except Exception:  # too little of the stream, or more than a chunk holds
        pass
    return b""


def _bag1_item(fields: dict[str, bytes], data: bytes, seen: set[int]) -> Iterator[tuple[str, Any]]:
    op = fields.get("op", b"\x00")[:1]
    if op == b"\x07":  # connection
        (cid,) = struct.unpack("<I", fields["conn"])
        if cid not in seen:
            seen.add(cid)
            f = record_fields(bytes(data))
            topic = fields.get("topic", b"").decode("utf-8", errors="replace")
            msgtype = f.get("type", b"").decode("utf-8", errors="replace")
            msgdef = f.get("message_definition", b"").decode("utf-8", errors="replace")
            yield "channel", (cid, Channel(topic, msgtype, "ros1", msgdef))
    elif op == b"\x02":  # message data
        (cid,) = struct.unpack("<I", fields["conn"])
        sec, nsec = struct.unpack("<II", fields["time"])
        yield "message", (cid, sec * 1_000_000_000 + nsec, bytes(data))


# -- ROS 2 ------------------------------------------------------------------------------------
def bag_metadata(folder: Path) -> dict[str, Any]:
    from ruamel.yaml import YAML

    from tdofdi_cli.files import read_small

    raw = read_small(folder / "metadata.yaml", "bag metadata", BadLog)
    try:
        meta = YAML(typ="safe").load(raw.decode("utf-8"))
        info = meta["rosbag2_bagfile_information"]
    except Exception as err:
        raise BadLog(f"{folder}: unreadable metadata.yaml ({short_error(err)})") from err
    if not isinstance(info, dict):
        raise BadLog(f"{folder}: metadata.yaml: rosbag2_bagfile_information is not a mapping")
    return info


def named_files(folder: Path, meta: dict[str, Any]) -> list[Path]:
    """The storage files a bag's ``metadata.yaml`` names, as paths from ``folder`` (not
    checked: :func:`storage_files` checks them). Bags of metadata version 3 and older name
    them from the folder's parent (``bag/bag_0.db3``), as rosbag2 reads them."""
    files = meta.get("relative_file_paths") or []
    if not isinstance(files, list):
        raise BadLog(f"{folder}: metadata.yaml: relative_file_paths is not a list")
    version = meta.get("version")
    base = folder.parent if isinstance(version, int) and version <= 3 else folder
    return [base / str(f) for f in files]


def storage_files(folder: Path, meta: dict[str, Any]) -> list[Path]:
    """The storage files of the bag in ``folder``: those its ``metadata.yaml`` names (or,
    naming none, the .db3 and .mcap files there). A named file must lie in the folder, its
    symbolic links resolved: a bag that names ``../other.mcap`` or ``/etc/x`` is refused, as
    the folder is what the user named (and what the input guard of a command covers)."""
    named = named_files(folder, meta)
    if not named:
        return sorted(p for p in folder.iterdir() if p.suffix in (".db3", ".mcap"))
    inside = os.path.realpath(folder).rstrip(os.sep) + os.sep
    for f in named:
        real = os.path.realpath(f)
        if not real.startswith(inside):
            shown = os.path.relpath(f, folder) if not f.is_absolute() else str(f)
            link = "," if real == os.path.abspath(f) else f", a link to {real},"
            raise BadLog(
                f"{folder}: metadata.yaml names {shown}{link} which is outside the bag "
                "folder; not reading it"
            )
    return named


def open_rosbag2(path: str, damage: Damage) -> Iterator[tuple[str, Any]]:
    """The channels and messages of a ROS 2 bag folder's storage files. Its metadata.yaml is
    read and its files checked (:func:`storage_files`) before this returns: a bag refused is
    a BadLog, not damage found while reading."""
    folder = Path(path)
    if folder.name == "metadata.yaml":
        folder = folder.parent
    meta = bag_metadata(folder)
    files = storage_files(folder, meta)
    return _rosbag2_items(meta, files, damage)


def _rosbag2_items(
    meta: dict[str, Any], files: list[Path], damage: Damage
) -> Iterator[tuple[str, Any]]:
    storage = meta.get("storage_identifier", "sqlite3")
    damage.expected_messages = meta.get("message_count")
    from tdofdi_cli.files import not_a_file

    why = {f: not_a_file(f) for f in files}
    present = [f for f in files if why[f] is None]
    if len(present) < len(files):
        unread = "; ".join(f"{f.name}: {why[f]}" for f in files if why[f] is not None)
        damage.error = (
            f"{len(files) - len(present)} of {len(files)} storage files unreadable ({unread})"
        )
    offset = 0
    for offset, f in enumerate(present):
        part = Damage()
        if storage == "mcap" or f.suffix == ".mcap":
            items = open_mcap(str(f), part)
        else:
            items = open_db3(str(f), part, count_expected=False)
        for what, item in items:  # channel ids made unique across the bag's files
            yield what, ((offset, item[0]), *item[1:])
        _merge(damage, part, f.name)


def _merge(total: Damage, part: Damage, name: str) -> None:
    total.bytes_total += part.bytes_total
    total.bytes_read += part.bytes_read
    if part.error:
        total.error = (
            f"{name}: {part.error}"
            if total.error is None
            else f"{total.error}; {name}: {part.error}"
        )


def open_db3(path: str, damage: Damage, count_expected: bool = True) -> Iterator[tuple[str, Any]]:
    """A rosbag2 sqlite3 file: topics table, then messages in insertion order, in batches.

    A file cut off at the end is refused by SQLite as a whole ("malformed": its header still
    counts the lost pages); it is then read from a copy whose header counts the pages that are
    there, up to the first lost page of the messages table."""
    damage.bytes_total += os.path.getsize(path)
    state: dict[str, Any] = {"last_id": -1, "topics": set(), "expected": count_expected}
    try:
        yield from _db3_rows(path, damage, state)
        damage.bytes_read = damage.bytes_total
        return
    except sqlite3.Error as err:
        damage.error = short_error(err)
    copy = _patched_copy(path)
    if copy is None:
        return
    try:
        yield from _db3_rows(copy, damage, state, step=1)
    except sqlite3.Error as err:
        damage.error += f"; read up to the damage ({short_error(err)})"
    else:
        damage.error += "; the pages that are there were read"
    finally:
        os.unlink(copy)


def _patched_copy(path: str) -> str | None:
    """A temporary copy of a cut-off SQLite file with its page count set to what is there."""
    import tempfile

    with open(path, "rb") as fh:
        head = fh.read(100)
    if len(head) < 100 or not head.startswith(b"SQLite format 3\x00"):
        return None
    (page,) = struct.unpack(">H", head[16:18])
    page = 65536 if page == 1 else page
    pages = os.path.getsize(path) // page
    if pages == 0:
        return None
    fd, tmp = tempfile.mkstemp(suffix=".db3")
    with os.fdopen(fd, "wb") as out, open(path, "rb") as fh:
        shutil.copyfileobj(fh, out)
        out.truncate(pages * page)
        out.seek(28)
        out.write(struct.pack(">I", pages))
    return tmp


def _db3_rows(
    path: str, damage: Damage, state: dict[str, Any], step: int = 8192
) -> Iterator[tuple[str, Any]]:
    """Channels, then messages ``step`` rows at a time (a failing fetch loses its rows: the
    salvage of a damaged file goes one row at a time)."""
    con = sqlite3.connect(f"file:{os.path.abspath(path)}?mode=ro&immutable=1", uri=True)
    try:
        defs: dict[str, str] = {}
        try:
            for typ, enc, text in con.execute(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"
            ):
                if enc in ("ros2msg", "ros2idl") and text:
                    defs[typ] = text
        except sqlite3.OperationalError:
            pass  # older bags carry no definitions: the typestore has the common types
        for tid, name, typ, fmt in con.execute(
            "SELECT id, name, type, serialization_format FROM topics"
        ):
            if tid not in state["topics"]:
                state["topics"].add(tid)
                enc = "cdr" if fmt == "cdr" else fmt
                yield "channel", (tid, Channel(name, typ, enc, defs.get(typ)))
        if state["expected"]:
            state["expected"] = False
            try:
                (damage.expected_messages,) = con.execute(
                    "SELECT COUNT(*) FROM messages"
                ).fetchone()
            except sqlite3.DatabaseError:
                pass
        cur = con.execute(
            "SELECT id, topic_id, timestamp, data FROM messages WHERE id > ? ORDER BY id",
            (state["last_id"],),
        )
        while True:
            rows = cur.fetchmany(step)
            if not rows:
                break
            state["last_id"] = rows[-1][0]
            by_topic: dict[int, list] = {}
            for _, tid, ts, data in rows:
                if isinstance(data, bytes) and isinstance(ts, int):  # damaged rows hold NULL
                    by_topic.setdefault(tid, []).append((ts, data))
            for tid, items in by_topic.items():
                yield make_batch(tid, items)
    finally:
        con.close()
