"""MCAP files, read record by record straight from a memory map.

Why not mcap's ``StreamReader``: it builds a Python object per record (about 3 µs each, more
than decoding a JointState), and stops at the first damaged chunk. Here a chunk is
decompressed (zstd, lz4 or none) and, where the file has message indexes (the MCAP default),
its messages are located with numpy from the index and handed on per channel as one batch
(``("batch", ...)`` items, see :func:`~tdofdi_cli.logs.topics.scan`); chunks without an index
are walked record by record. A chunk that cannot be decompressed is skipped and counted; a
record cut off ends the reading (a truncated file), and what came before is kept, including
the whole messages at the start of a chunk the file ends in (decompressed as a stream).

Channels with ``cdr`` (ROS 2), ``ros1`` and ``json`` message encodings are read; the schema
(``ros2msg``/``ros1msg`` definition, or a JSON schema) gives the type name and, for types
outside rosbags' typestores, the definition.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from tdofdi_cli.logs.topics import Channel, Damage

# What the records are read from: a memory-mapped file, or a chunk's decompressed bytes.
Buffer = bytes | bytearray | memoryview | mmap.mmap
MAGIC = b"\x89MCAP0\r\n"
_ENCODINGS = {"cdr": "cdr", "ros1": "ros1", "json": "json"}
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_STATISTICS, _OP_DATA_END = 0x06, 0x07, 0x0B, 0x0F
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MSG_HEAD = 9 + _MSG.size  # opcode + length + the fields above: where a message's data starts


def short_error(err: BaseException) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _string(buf: Buffer, o: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, o)
    return bytes(buf[o + 4 : o + 4 + n]).decode("utf-8", errors="replace"), o + 4 + n


# No chunk of a robot log holds more than this uncompressed (writers make chunks of 1-4 MiB):
# a chunk that says it does, or decompresses to more, is skipped as damaged (a chunk of a
# few hundred KiB can hold gigabytes of zeros).
CHUNK_LIMIT = 256 * 2**20
# Compressed bytes fed to a stream decompressor at a time: at most a few tens of MiB out.
_FEED = 1024


def _too_large(size: float) -> ValueError:
    return ValueError(
        f"a chunk of {size / 2**20:.4g} MiB uncompressed, over the {CHUNK_LIMIT >> 20} MiB a "
        "log's chunk holds (a decompression bomb, or damage): skipped"
    )


def _decompress(compression: str, data: Buffer, size: int) -> bytes:
    """A chunk's bytes, decompressed to the ``size`` its record gives and never beyond it."""
    if size > CHUNK_LIMIT:
        raise _too_large(size)
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data), max_length=size + 1)
        if len(out) > size:
            raise ValueError(f"the chunk decompresses to more than the {size} bytes it says")
        return out
    raise ValueError(f"unknown chunk compression {compression!r}")


def bounded_stream(decompress: Any, data: bytes) -> bytes:
    """As much of ``data`` as the stream decompressor ``decompress`` (its ``decompress``
    method) gives, fed :data:`_FEED` bytes at a time, up to :data:`CHUNK_LIMIT`: ValueError
    beyond it."""
    parts: list[bytes] = []
    total = 0
    for i in range(0, len(data), _FEED):
        part = decompress(data[i : i + _FEED])
        total += len(part)
        if total > CHUNK_LIMIT:
            raise _too_large(total)
        parts.append(part)
    return b"".join(parts)


class _Reader:
    def __init__(self, damage: Damage) -> None:
        self.damage = damage
        self.schemas: dict[int, tuple[str, str, bytes]] = {}
        self.channels: set[int] = set()
        self.bad_chunks = 0
        self.first_chunk_error: str | None = None

    def schema(self, buf: Buffer, o: int) -> None:
        (sid,) = struct.unpack_from("<H", buf, o)
        name, o = _string(buf, o + 2)
        enc, o = _string(buf, o)
        (n,) = struct.unpack_from("<I", buf, o)
        self.schemas[sid] = (name, enc, bytes(buf[o + 4 : o + 4 + n]))

    def channel(self, buf: Buffer, o: int) -> Iterator[tuple[str, Any]]:
        cid, sid = struct.unpack_from("<HH", buf, o)
        topic, o = _string(buf, o + 4)
        enc, o = _string(buf, o)
        if cid in self.channels:
            return
        self.channels.add(cid)
        name, senc, sdata = self.schemas.get(sid, (topic, "", b""))
        msgdef = sdata.decode("utf-8", errors="replace") if senc in ("ros2msg", "ros1msg") else None
        yield "channel", (cid, Channel(topic, name, _ENCODINGS.get(enc, enc or "other"), msgdef))

    def walk(self, buf: Buffer, start: int, end: int, messages: bool) -> Iterator[tuple[str, Any]]:
        """Records in ``buf[start:end]``: schemas and channels, and messages if asked."""
        o = start
        while o + 9 <= end:
            op, n = _REC.unpack_from(buf, o)
            nxt = o + 9 + n
            if nxt > end:
                raise ValueError("record cut off")
            if op != _OP_MESSAGE or messages:
                yield from self.record(op, buf, o, nxt)
            o = nxt

    def record(self, op: int, buf: Buffer, o: int, nxt: int) -> Iterator[tuple[str, Any]]:
        """A message, schema or channel record at ``o`` (others are passed over)."""
        if op == _OP_MESSAGE:
            cid, _, log_ns, _ = _MSG.unpack_from(buf, o + 9)
            yield "message", (cid, log_ns, bytes(buf[o + _MSG_HEAD : nxt]))
        elif op == _OP_SCHEMA:
            self.schema(buf, o + 9)
        elif op == _OP_CHANNEL:
            yield from self.channel(buf, o + 9)

    def chunk(self, buf: Buffer, o: int, index: dict[int, np.ndarray]) -> Iterator[tuple[str, Any]]:
        _, _, size, crc = struct.unpack_from("<QQQI", buf, o)
        compression, o = _string(buf, o + 28)
        (n,) = struct.unpack_from("<Q", buf, o)
        try:
            inner = _decompress(compression, buf[o + 8 : o + 8 + n], size)
            if len(inner) != size:
                raise ValueError(f"{len(inner)} bytes where the chunk says {size}")
            if crc and zlib.crc32(inner) != crc:
                raise ValueError("CRC mismatch")
        except Exception as err:  # zstd/lz4 raise their own kinds on damaged bytes
            self.bad_chunks += 1
            if self.first_chunk_error is None:
                self.first_chunk_error = short_error(err)
            return
        known = all(cid in self.channels for cid in index)
        if not index or not known:
            # Channels and schemas live in the chunk: walk it (and take its messages too
            # when there is no index to locate them).
            yield from self.walk(inner, 0, len(inner), messages=not index)
        if not index:
            return
        arr = np.frombuffer(inner, dtype=np.uint8)
        for cid, offsets in index.items():
            offs = offsets[(offsets >= 0) & (offsets + _MSG_HEAD <= len(inner))]
            if len(offs) == 0:
                continue
            lens = _u64(arr, offs + 1) - (_MSG.size)
            log_ns = _u64(arr, offs + 9 + 6).astype(np.int64)
            data_at = offs + _MSG_HEAD
            ok = (arr[offs] == _OP_MESSAGE) & (data_at + lens <= len(inner))
            if not ok.all():
                self.bad_chunks += 1
                offs, lens, log_ns, data_at = offs[ok], lens[ok], log_ns[ok], data_at[ok]
            yield "batch", (cid, log_ns, inner, data_at.astype(np.int64), lens.astype(np.int64))

    def partial_chunk(self, buf: Buffer, o: int) -> Iterator[tuple[str, Any]]:
        """The whole records at the start of a chunk cut off by the end of the file."""
        end = len(buf)
        if o + 28 + 4 > end:
            return
        try:
            compression, o = _string(buf, o + 28)
            data = bytes(buf[o + 8 : end])
            if compression == "zstd":
                import zstandard

                inner = bounded_stream(
                    zstandard.ZstdDecompressor().decompressobj().decompress, data
                )
            elif compression == "lz4":
                import lz4.frame

                inner = bounded_stream(lz4.frame.LZ4FrameDecompressor().decompress, data)
            elif compression == "":
                inner = data
            else:
                return
        except Exception:  # too little of the compressed stream to decode
            return
        try:
            yield from self.walk(inner, 0, len(inner), messages=True)
        except ValueError:
            pass  # the last record is cut off: the ones before it were handed on


def _u64(arr: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Little-endian uint64 at byte offsets ``at`` of ``arr``."""
    b = arr[at[:, None] + np.arange(8)]
    return np.ascontiguousarray(b).view("<u8")[:, 0]


def _message_index(buf: Buffer, o: int) -> tuple[int, np.ndarray]:
    (cid,) = struct.unpack_from("<H", buf, o)
    (n,) = struct.unpack_from("<I", buf, o + 2)
    pairs = np.frombuffer(buf, dtype="<u8", count=n // 8, offset=o + 6).reshape(-1, 2)
    return cid, pairs[:, 1].astype(np.int64)


_DROP_EVERY = 4 << 20


def _forget(buf: Buffer, start: int, end: int) -> int:
    """Let the kernel drop the pages of ``buf[start:end]`` already read, so that a long
    memory-mapped file does not count in full towards the resident set; returns the new
    start (page aligned)."""
    page = mmap.PAGESIZE
    end = end // page * page
    if isinstance(buf, mmap.mmap) and hasattr(mmap, "MADV_DONTNEED") and end > start:
        try:
            buf.madvise(mmap.MADV_DONTNEED, start, end - start)
        except OSError:
            pass
    return max(start, end)


def mcap_stream(buf: Buffer, damage: Damage) -> Iterator[tuple[str, Any]]:
    """Yield ("channel", (id, Channel)), ("message", ...) and ("batch", ...) items."""
    size = len(buf)
    if bytes(buf[:8]) != MAGIC:
        damage.error = "no MCAP magic at the start"
        return
    r = _Reader(damage)
    o = 8
    dropped = 0
    ended = False
    pending: int | None = None  # a chunk waiting for the message indexes that follow it
    index: dict[int, np.ndarray] = {}
    try:
        while o + 9 <= size:
            op, n = _REC.unpack_from(buf, o)
            body, nxt = o + 9, o + 9 + n
            if nxt > size:
                if pending is not None:
                    # The cut hit the message indexes after this chunk: the ones read may not
                    # cover every channel, so the chunk's own records are walked instead.
                    yield from r.chunk(buf, pending, {} if op == _OP_MESSAGE_INDEX else index)
                    pending = None
                if op == _OP_CHUNK:  # the chunk being written when the recording stopped
                    yield from r.partial_chunk(buf, body)
                raise ValueError("record cut off (the file is truncated)")
            if op == _OP_MESSAGE_INDEX and pending is not None:
                cid, offs = _message_index(buf, body)
                index[cid] = offs
            else:
                if pending is not None:
                    yield from r.chunk(buf, pending, index)
                    pending, index = None, {}
                if op == _OP_CHUNK:
                    pending = body
                elif op in (_OP_MESSAGE, _OP_SCHEMA, _OP_CHANNEL):
                    yield from r.record(op, buf, o, nxt)
                elif op == _OP_STATISTICS:
                    (damage.expected_messages,) = struct.unpack_from("<Q", buf, body)
                elif op == _OP_DATA_END:
                    ended = True
                elif op == _OP_FOOTER:
                    ended = True
                    tail = nxt + len(MAGIC)
                    if size > tail and bytes(buf[nxt:tail]) == MAGIC:
                        damage.appended = size - tail  # the file ends here; the rest is not ours
                        damage.bytes_read = tail
                        break
            o = nxt
            damage.bytes_read = o
            # (not the pages of a chunk still to be read: read again, they would stay)
            done = o if pending is None else pending
            if done - dropped > _DROP_EVERY:
                dropped = _forget(buf, dropped, done)
        if pending is not None:
            yield from r.chunk(buf, pending, index)
    except (ValueError, struct.error, IndexError) as err:
        damage.error = short_error(err)
    if r.bad_chunks:
        text = f"{r.bad_chunks} damaged chunks skipped ({r.first_chunk_error or 'bad index'})"
        damage.error = text if damage.error is None else f"{damage.error}; {text}"
    elif damage.error is None and not ended:
        damage.error = "no end-of-data record: the file is truncated"
    if damage.appended and damage.error is None:
        damage.error = f"{damage.appended} bytes of other data appended after the MCAP file's end"


def open_mcap(path: str, damage: Damage) -> Iterator[tuple[str, Any]]:
    from tdofdi_cli.logs.source import is_stream, stream_bytes

    if is_stream(path):  # stdin or a pipe: its bytes, read once
        data = stream_bytes(path)
        damage.bytes_total += len(data)
        yield from mcap_stream(data, damage)
        return
    size = os.path.getsize(path)
    damage.bytes_total += size
    if size == 0:
        damage.error = "empty file"
        return
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        yield from mcap_stream(buf, damage)
