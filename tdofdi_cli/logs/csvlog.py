"""CSV logs: the INTERFACE convention, UR RTDE recordings, and any CSV through a column mapping.

Layouts, tried in this order:

- a column mapping (``columns=``, the ``--columns`` option): comma-separated ``ROLE=NAME``
  items, ROLE one of ``time``, ``pos``, ``tau``, ``vel``, ``time_unit``. NAME of ``pos``,
  ``tau`` and ``vel`` is a pattern with ``{joint}`` (the model's joint name), ``{i}`` (0-based
  joint index in model order) or ``{n}`` (1-based); ``time`` is a column name;
  ``time_unit`` is ``s``, ``ms``, ``us`` or ``ns`` (default: recognised, see below). Example:
  ``time=stamp,time_unit=ns,pos=q{n},tau=u_cmd{n}``. A missing ``time`` entry with
  ``--sample-time`` numbers the rows.
- UR RTDE recordings (``rtde`` record scripts; space-delimited; recognised by the
  ``timestamp`` and ``actual_q_0`` columns): ``timestamp`` (s), ``actual_q_<i>`` (rad),
  ``target_moment_<i>`` (N m, the commanded torque), ``actual_qd_<i>`` (rad/s), with 0-based
  suffixes mapped to the model's joints in model order.
- the INTERFACE convention: ``time`` (s), ``pos.<joint>``, ``tau.<joint>``, optional
  ``vel.<joint>``.

The delimiter (comma, semicolon, tab or white space) is taken from the header line. A
gzip-compressed CSV (``.csv.gz``, recognised by its content, the gzip magic bytes, not by its
name) is read as it is, from a file or from stdin.

Time unit (``time_unit`` setting / ``--time-unit``, or ``time_unit=`` in ``--columns``;
default ``auto``): a time column of numbers with fractions is seconds. A column of whole
numbers is recognised from its magnitude and steps (:func:`time_unit_of`): epoch stamps by
their size (about 1.7e18 ns, 1.7e15 µs, 1.7e12 ms, 1.7e9 s), relative stamps by the unit that
makes the median step a plausible controller period (20 µs .. 1 s, the one nearest 1 ms). A
column that counts samples (0, 1, 2, ...: the Kinova Gen3 recordings' ``Time``) is a sample
index: with ``--sample-time`` it is read as one (sample k at k T); without, its steps of 1
read as milliseconds, which is right for a 1 kHz controller and said in ``inspect``.
Whole-number stamps are differenced as integers, so epoch nanoseconds lose nothing. A period
of a second or more, or a non-finite one, is refused, naming the unit the numbers look like.
"""

from __future__ import annotations

import gzip
import io
import os
import re
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np

from tdofdi_cli.errors import BadLog, BadOptions
from tdofdi_cli.logs.defects import RawSamples
from tdofdi_cli.logs.detect import GZIP_ERRORS, GZIP_MAGIC
from tdofdi_cli.logs.pieces import count, diffs, median, spans
from tdofdi_cli.logs.spill import log_zeros
from tdofdi_cli.quote import shown
from tdofdi_cli.wallclock import plural

if TYPE_CHECKING:
    from tdofdi_cli.logs.options import ReadOptions

_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
TIME_UNITS = ("auto", *_UNITS)
# Plausible controller periods, s.
_PERIOD_RANGE = (20e-6, 1.0)
# Epoch magnitudes: the smallest plausible stamp in each unit (2001-09-09 = 1e9 s).
_EPOCH = {"ns": 1e17, "us": 1e14, "ms": 1e11}
# Below this size a CSV whose columns are all wanted is parsed without usecols (faster).
_WHOLE_PARSE_BYTES = 256 * 2**20
_ROLES = ("time", "pos", "tau", "vel", "time_unit")


@dataclass(frozen=True)
class ColumnMap:
    """Which CSV column holds what; ``pos``/``tau``/``vel`` are patterns (see module doc)."""

    name: str
    time: str | None
    pos: str
    tau: str
    vel: str | None
    time_unit: str | None = None  # None: recognised (see the module docstring)

    def columns(self, pattern: str, joints: tuple[str, ...]) -> list[str]:
        return [pattern.format(joint=j, i=i, n=i + 1) for i, j in enumerate(joints)]


INTERFACE = ColumnMap("csv", "time", "pos.{joint}", "tau.{joint}", "vel.{joint}")
RTDE = ColumnMap("rtde-csv", "timestamp", "actual_q_{i}", "target_moment_{i}", "actual_qd_{i}")


def parse_column_map(spec: str) -> ColumnMap:
    """Parse a ``--columns`` mapping (``ROLE=NAME,...``); BadOptions naming what is wrong."""
    items: dict[str, str] = {}
    for part in spec.split(","):
        part = part.strip()
        if not part:
            continue
        role, sep, name = part.partition("=")
        role = role.strip()
        if not sep or role not in _ROLES or not name.strip():
            raise BadOptions(
                f"--columns item {part!r}: expected ROLE=NAME with ROLE one of {', '.join(_ROLES)}"
            )
        items[role] = name.strip()
    for role in ("pos", "tau"):
        if role not in items:
            raise BadOptions(f"--columns needs a {role}=PATTERN item (e.g. {role}=q{{n}})")
        if not re.search(r"\{(joint|i|n)\}", items[role]):
            raise BadOptions(
                f"--columns {role}={items[role]}: the pattern needs {{joint}}, {{i}} or {{n}}"
            )
    unit = items.get("time_unit")
    if unit is not None and unit not in _UNITS:
        raise BadOptions(f"--columns time_unit={unit}: expected one of {', '.join(_UNITS)}")
    return ColumnMap(
        "csv-mapped", items.get("time"), items["pos"], items["tau"], items.get("vel"), unit
    )


def forget_stdin() -> None:
    """Start a new command: the next ``-`` (or pipe) reads its stream again (the CLI calls
    this)."""
    from tdofdi_cli.logs.source import forget

    forget()


def csv_source(path: str) -> str | io.BytesIO:
    """A path, or for ``-``, a pipe or a FIFO the bytes of the stream, read once per command
    (inspect looks at them twice; :mod:`.source`)."""
    from tdofdi_cli.logs.source import is_stream, stream_bytes

    if is_stream(path):
        return io.BytesIO(stream_bytes(path))
    return path


def _is_gzip(source: str | io.BytesIO) -> bool:
    """Whether a CSV source is gzip-compressed (by its first two bytes)."""
    if isinstance(source, io.BytesIO):
        return source.getvalue()[:2] == GZIP_MAGIC
    with open(source, "rb") as fh:
        return fh.read(2) == GZIP_MAGIC


# The first read of a CSV text, for its header; a longer header line is read up to
# HEADER_BYTES (the comments before it included).
HEAD_BYTES = 65536
HEADER_BYTES = 16 * 2**20
# The most columns a CSV log may name: pandas' parser needs about 750 bytes a column however
# few it keeps (a peak of 186 MB at 100 k columns, 750 MB at 1 M), and no recorder writes more.
COLUMN_LIMIT = 200_000


class LongLines(io.RawIOBase):
    """A byte stream of ``fh``'s lines less those longer than ``limit`` bytes (their newline
    counted), which are dropped whole and counted in ``dropped``; ``fh`` is read ``piece``
    bytes at a time (at most ``limit``), so that no more than ``limit`` bytes of one line are
    ever held."""

    def __init__(self, fh: BinaryIO | Expansion, limit: int, piece: int = 1 << 20) -> None:
        self.fh, self.limit, self.piece = fh, limit, min(piece, limit)
        self.partial: list[bytes] = []  # the line being read, while it is within the limit
        self.held = 0  # its length
        self.dropping = False  # within a line over the limit
        self.dropped = 0
        self.out = b""  # whole lines, given from ``at`` on
        self.at = 0

    def readable(self) -> bool:
        return True

    def readinto(self, b: Any) -> int:
        while self.at >= len(self.out):
            more = self._next()
            if more is None:
                return 0
            self.out, self.at = more, 0
        n = min(len(b), len(self.out) - self.at)
        b[:n] = self.out[self.at : self.at + n]
        self.at += n
        return n

    def _next(self) -> bytes | None:
        """The next whole lines (None at the end of ``fh``)."""
        while True:
            block = self.fh.read(self.piece)
            if not block:  # the end: a last line without its newline
                if self.dropping:
                    self.dropping = False
                    self.dropped += 1
                tail = b"".join(self.partial)
                self.partial, self.held = [], 0
                return tail or None
            if self.dropping:  # the rest of a line over the limit
                nl = block.find(b"\n")
                if nl < 0:
                    continue
                self.dropping = False
                self.dropped += 1
                block = block[nl + 1 :]
            last = block.rfind(b"\n")
            if last < 0:
                self._hold(block)
                continue
            first = block.find(b"\n")
            head = b""
            if self.held + first + 1 > self.limit:  # the line held ends here: too long
                self.dropped += 1
            else:
                head = b"".join(self.partial) + block[: first + 1]
            self.partial, self.held = [], 0
            body = block[first + 1 : last + 1]
            self._hold(block[last + 1 :])
            out = head + body
            if out:
                return out

    def _hold(self, piece: bytes) -> None:
        if self.dropping or not piece:
            return
        if self.held + len(piece) > self.limit:
            self.partial, self.held, self.dropping = [], 0, True
        else:
            self.partial.append(piece)
            self.held += len(piece)


# The longest line a chunk-parsed CSV text may hold, bytes (its newline counted). A longer
# one is no row of a log (a recorder's NUL-filled tail after a power cut, a binary file with
# no line breaks) and pandas' parser would hold it whole (3.3 GB for a 3 GB line): it is
# skipped, and the log's warnings count it. The header's limit is the same.
LINE_BYTES = HEADER_BYTES


# The most a gzip CSV may expand, once past its first EXPANSION_AFTER bytes of text: a log's
# numbers compress 3-10 times, one that repeats a row for hours some 50 times; more is a
# compression bomb (a 3 GB line in 3 MB), refused before it costs the time of its text.
EXPANSION_LIMIT = 256
EXPANSION_AFTER = 64 * 2**20


class Expansion:
    """The decompressed text of ``gz`` (reading ``raw``), refused with BadLog naming ``path``
    as soon as more than :data:`EXPANSION_AFTER` bytes of it came from fewer than
    1 / :data:`EXPANSION_LIMIT` as many compressed bytes."""

    def __init__(self, gz: gzip.GzipFile, raw: BinaryIO, path: str) -> None:
        self.gz, self.raw, self.path = gz, raw, path
        self.text = 0

    def read(self, size: int = -1) -> bytes:
        data = self.gz.read(size)
        self.text += len(data)
        if self.text > EXPANSION_AFTER and self.text > EXPANSION_LIMIT * max(self.raw.tell(), 1):
            raise BadLog(
                f"{self.path}: the gzip text expands more than {EXPANSION_LIMIT} times (a "
                "compression bomb, or one row repeated for hours): decompress it and give "
                "the plain file"
            )
        return data

    def close(self) -> None:
        self.gz.close()


@contextmanager
def _lines(
    source: str | io.BytesIO, compressed: bool, path: str
) -> Iterator[tuple[BinaryIO, LongLines]]:
    """The text of ``source`` (decompressed, :class:`Expansion`) without its lines over
    :data:`LINE_BYTES`, for pandas' parser, and the :class:`LongLines` that drops them;
    closed after."""
    raw: BinaryIO = source if isinstance(source, io.BytesIO) else open(source, "rb")
    text: BinaryIO | Expansion = (
        Expansion(gzip.GzipFile(fileobj=raw), raw, path) if compressed else raw
    )
    guard = LongLines(text, LINE_BYTES)
    stream = io.BufferedReader(guard, 1 << 20)
    try:
        yield stream, guard
    finally:
        stream.close()
        text.close()
        if raw is not source:
            raw.close()


def _head(source: str | io.BytesIO, size: int = HEAD_BYTES) -> bytes:
    """The first ``size`` bytes of the CSV text, decompressed if the source is gzip."""
    fh = io.BytesIO(source.getvalue()) if isinstance(source, io.BytesIO) else open(source, "rb")
    with fh:
        if fh.read(2) != GZIP_MAGIC:
            fh.seek(0)
            return fh.read(size)
        fh.seek(0)
        with gzip.GzipFile(fileobj=fh) as gz:
            out = b""
            while len(out) < size:  # a short read is the end of the stream, or a damaged one
                chunk = gz.read(size - len(out))
                if not chunk:
                    break
                out += chunk
            return out


# Compressed bytes from the start of a gzip file whose ratio estimates the text's size.
RATIO_BYTES = 1 << 20


def text_size(source: str | io.BytesIO) -> int:
    """The size of a CSV source's text in bytes (decompressed, for gzip: :func:`_text_size`)."""
    return _text_size(source, _is_gzip(source))


def _text_size(source: str | io.BytesIO, compressed: bool) -> int:
    """The size of the CSV text in bytes; for gzip, the larger of the size the trailer
    records (modulo 4 GiB, and the last member's only) and the file's size times the ratio of
    its first :data:`RATIO_BYTES` (a text of a few GB in a file of a few MB: either alone may
    under-estimate it, and the parse strategy, whole or in chunks, depends on it)."""
    if isinstance(source, io.BytesIO):
        data = bytes(source.getbuffer())
    else:
        size = os.path.getsize(source)
        if not compressed or size < 18:
            return size
        with open(source, "rb") as fh:
            head = fh.read(RATIO_BYTES)
            fh.seek(-4, os.SEEK_END)
            trailer = fh.read(4)
        return max(size, int.from_bytes(trailer, "little"), _ratio_size(head, size))
    if not compressed or len(data) < 18:
        return len(data)
    trailer_size = int.from_bytes(data[-4:], "little")
    return max(len(data), trailer_size, _ratio_size(data[:RATIO_BYTES], len(data)))


def _ratio_size(head: bytes, size: int) -> int:
    """``size`` compressed bytes times the ratio of ``head``, their start (0 when it does not
    decompress)."""
    import zlib

    out = zlib.decompressobj(wbits=31)
    try:
        text = out.decompress(head, CHUNKED_BYTES)
    except zlib.error:
        return 0
    used = len(head) - len(out.unconsumed_tail)
    return int(len(text) * size / used) if used else 0


def header_names(source: str | io.BytesIO) -> tuple[list[str], str]:
    """Column names and the delimiter, from the first non-comment line."""
    names, delim, _ = _header_line(source)
    return names, delim


def _header_line(source: str | io.BytesIO) -> tuple[list[str], str, int]:
    """Column names (a UTF-8 byte-order mark dropped, quotes removed, blanks stripped), the
    delimiter, and how many lines (blank or ``#`` comments) come before the header."""
    import csv

    size = HEAD_BYTES
    while True:  # the head read again, longer, until it holds the whole header line
        try:
            raw = _head(source, size)
        except (EOFError, zlib.error, gzip.BadGzipFile) as err:
            raise BadLog(f"damaged gzip stream ({err})") from err
        text = raw.decode("utf-8", errors="replace").removeprefix("\ufeff")
        lines = text.splitlines(keepends=True)
        skipped = next(
            (k for k, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")),
            None,
        )
        whole = len(raw) < size  # the whole text
        if whole or (skipped is not None and lines[skipped].endswith(("\n", "\r"))):
            break
        if size >= HEADER_BYTES:
            raise BadLog(
                f"no header line within the first {HEADER_BYTES // 2**20} MiB "
                "(a header that long, or no line breaks: not a CSV log)"
            )
        size = min(4 * size, HEADER_BYTES)
    if skipped is None:
        raise BadLog("empty CSV log (no header row)")
    line = lines[skipped].rstrip("\r\n")
    for delim in (",", ";", "\t"):
        if delim in line:
            names = next(csv.reader([line], delimiter=delim, skipinitialspace=True))
            return _columns([c.strip() for c in names]), delim, skipped
    return _columns(line.split()), r"\s+", skipped


def _columns(names: list[str]) -> list[str]:
    """``names``, unless there are more than :data:`COLUMN_LIMIT` (BadLog)."""
    if len(names) > COLUMN_LIMIT:
        raise BadLog(
            f"a header of {len(names)} columns, over the {COLUMN_LIMIT} a CSV log may have "
            "(parsing it would take about 750 bytes of memory a column): not read"
        )
    return names


def _duplicates(names: list[str], wanted: list[str]) -> list[str]:
    """Needed columns that appear more than once in the header (which copy? refused)."""
    seen: dict[str, int] = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    return [c for c in wanted if seen.get(c, 0) > 1]


def time_unit_of(values: np.ndarray, base: float = 0.0) -> str | None:
    """The unit whole-number stamps ``values + base`` look like (see the module docstring);
    None for a column that counts samples (0, 1, 2, ...) or that gives no plausible period in
    any unit."""
    finite = sum(int(np.count_nonzero(np.isfinite(values[s]))) for s in spans(len(values)))
    if finite < 2:
        return "s"
    first = np.inf
    for s in spans(len(values)):
        x = values[s]
        x = np.abs(x[np.isfinite(x)] + base)
        if x.size:
            first = min(first, float(x.min()))
    for unit, size in _EPOCH.items():
        if first >= size:
            return unit
    steps = diffs(values, finite=True, positive=True)
    n = count(steps)
    if n == 0:
        return "s"
    return _unit_for_step(median(steps, n))


def _counts(values: np.ndarray) -> bool:
    """Whether the finite values step by exactly 1 (at least one step)."""
    steps = diffs(values, finite=True)
    return count(steps) > 0 and all(bool(np.all(d == 1)) for d in steps())


def _unit_for_step(step: float) -> str | None:
    """The unit in which a median step of ``step`` (in the column's numbers) is a plausible
    controller period (the one nearest 1 ms), or None."""
    best, score = None, np.inf
    for unit, scale in _UNITS.items():
        period = step * scale
        if _PERIOD_RANGE[0] <= period < _PERIOD_RANGE[1]:
            d = abs(np.log10(period / 1e-3))
            if d < score:
                best, score = unit, d
    return best


# Text from this size on is parsed in chunks of CHUNK_ROWS rows (a long log's frame of every
# field would be several times the arrays read from it: 1 GB for 2.4 M 6-joint rows).
CHUNKED_BYTES = 64 * 2**20
CHUNK_ROWS = 32768


def _line_bound(path: str | io.BytesIO) -> int:
    """Lines in a plain text file (newlines + 1): at least its rows."""
    if isinstance(path, io.BytesIO):
        return path.getvalue().count(b"\n") + 1
    count = 1
    with open(path, "rb") as fh:
        while block := fh.read(16 * 2**20):
            count += block.count(b"\n")
    return count


class MixedTime(Exception):
    """An integer time column in some chunks and not in others (a missing stamp makes a
    chunk's column float): parsed again in one piece, as a shorter log would be."""


class _Columns:
    """The arrays a CSV log gives, filled from one frame or chunk after chunk."""

    def __init__(
        self,
        pos_c: list[str],
        tau_c: list[str],
        vel_c: list[str],
        time_c: str | None,
        path: str,
        skipped: int,
    ) -> None:
        self.names = (pos_c, tau_c, vel_c)
        self.time_c, self.path, self.skipped = time_c, path, skipped
        self.rows = 0
        self.converted = 0
        self.parts: list[tuple[np.ndarray | None, ...]] = []
        self.int_time: bool | None = None
        self.capacity: int | None = None
        self.filled: list[np.ndarray | None] | None = None

    def chunked(self, pd: Any, source: str | io.BytesIO, options: dict[str, Any]) -> int:
        """Fill the arrays chunk after chunk; the lines over :data:`LINE_BYTES` skipped."""
        # A plain file's lines bound its rows: the arrays are made once and filled in place
        # (pages past the rows read are never touched, so they take no memory).
        compressed = options["compression"] is not None
        self.capacity = None if compressed else _line_bound(source)
        plain = {**options, "compression": None}
        with _lines(source, compressed, self.path) as (text, guard):
            with pd.read_csv(text, chunksize=CHUNK_ROWS, **plain) as reader:
                for chunk in reader:
                    self.add(pd, chunk, final=False)
        self.finish()
        return guard.dropped

    def add(self, pd: Any, frame: Any, final: bool = True) -> None:
        arrays = self.convert(pd, frame)
        self.store(arrays, len(frame))
        if final:
            self.finish()

    def convert(self, pd: Any, frame: Any) -> tuple[np.ndarray | None, ...]:
        """The frame's (positions, torques, velocities, integer times, float times); counts
        its rows (row numbers in messages are the log's)."""
        frame.columns = [str(c).strip() for c in frame.columns]
        numeric = {c for c in frame.columns if pd.api.types.is_numeric_dtype(frame[c])}
        first_row = self.converted

        def block(cols: list[str]) -> np.ndarray:
            if all(c in numeric for c in cols):  # the common case: one conversion, no loop
                # pandas may hand out a read-only view of its own block: the arrays are the
                # log's, marked in place later (plausible.Tally), so a copy then
                return np.require(frame[cols].to_numpy(dtype=float), requirements="W")
            out = np.empty((len(frame), len(cols)))
            for i, c in enumerate(cols):
                col = frame[c]
                if not pd.api.types.is_numeric_dtype(col):
                    conv = pd.to_numeric(col, errors="coerce")
                    bad = conv.isna() & col.notna() & (col.astype(str).str.strip() != "")
                    if bad.any():
                        row = first_row + int(np.flatnonzero(bad.to_numpy())[0])
                        raise BadLog(
                            f"{self.path}: row {row + 2 + self.skipped}, column {c!r}: "
                            f"{shown(col.iloc[row - first_row])} is not a number"
                        )
                    col = conv
                out[:, i] = col.to_numpy(dtype=float)
            return out

        pos_c, tau_c, vel_c = self.names
        part = [block(pos_c), block(tau_c), block(vel_c) if vel_c else None]
        tail: tuple[Any, ...] = (None, None)
        if self.time_c is not None:
            integer = bool(pd.api.types.is_integer_dtype(frame[self.time_c]))
            if self.int_time is not None and integer != self.int_time:
                raise MixedTime
            self.int_time = integer
            tail = (
                (frame[self.time_c].to_numpy(dtype=np.int64), None)
                if integer
                else (None, block([self.time_c])[:, 0])
            )
        self.converted += len(frame)
        return (*part, *tail)

    def store(self, arrays: tuple[np.ndarray | None, ...], k: int) -> None:
        if self.capacity is not None and self.rows + k <= self.capacity:
            if self.filled is None:
                self.filled = [
                    None if a is None else np.empty((self.capacity, *a.shape[1:]), a.dtype)
                    for a in arrays
                ]
            for dst, a in zip(self.filled, arrays):
                if (dst is None) != (a is None):
                    raise MixedTime
                if dst is not None and a is not None:
                    dst[self.rows : self.rows + k] = a
        else:
            if self.filled is not None:  # more rows than lines: never, but stay correct
                self.parts.append(tuple(None if f is None else f[: self.rows] for f in self.filled))
                self.filled, self.capacity = None, None
            self.parts.append(arrays)
        self.rows += k

    def finish(self) -> None:
        if self.filled is not None:
            self.parts = [tuple(None if f is None else f[: self.rows] for f in self.filled)]
            self.filled = None

        def joined(i: int) -> np.ndarray | None:
            got = [p[i] for p in self.parts]
            if not got or got[0] is None:
                return None
            out = got[0] if len(got) == 1 else np.concatenate(got)  # type: ignore[arg-type]
            self.parts = [(*p[:i], None, *p[i + 1 :]) for p in self.parts]  # freed as joined
            return out

        self.pos, self.tau, self.vel = joined(0), joined(1), joined(2)
        self.time_int, self.time_float = joined(3), joined(4)
        n = len(self.names[0])
        if self.pos is None:  # no rows at all
            self.pos, self.tau = np.empty((0, n)), np.empty((0, len(self.names[1])))
        self.parts = []


def read_csv_samples(
    path: str, joints: tuple[str, ...], options: ReadOptions
) -> tuple[RawSamples, str]:
    """Read the columns the observer needs; returns the raw samples and the layout name."""
    o = options
    return csv_reader(path, joints, o.sample_time, o.want_velocity, o.columns, o.time_unit).read()


@dataclass
class CsvReader:
    """A CSV log's layout, resolved from its header: :meth:`read` reads it whole,
    :meth:`chunks` row chunk after row chunk (:mod:`.stream`, the block-wise path)."""

    path: str
    source: str | io.BytesIO
    compressed: bool
    options: dict[str, Any]
    cmap: ColumnMap
    pos_c: list[str]
    tau_c: list[str]
    vel_c: list[str]
    has_vel: bool
    time_c: str | None
    skipped: int
    sample_time: float | None
    time_unit: str
    long_lines: int = 0  # lines over LINE_BYTES the last chunked pass skipped

    def new_columns(self) -> _Columns:
        vel = self.vel_c if self.has_vel else []
        return _Columns(self.pos_c, self.tau_c, vel, self.time_c, self.path, self.skipped)

    def read(self) -> tuple[RawSamples, str]:
        import pandas as pd

        path, source, compressed, options = self.path, self.source, self.compressed, self.options
        if isinstance(source, io.BytesIO):
            source.seek(0)
        cols = self.new_columns()
        pos_c, tau_c, vel_c, has_vel, time_c, skipped = (
            self.pos_c,
            self.tau_c,
            self.vel_c,
            self.has_vel,
            self.time_c,
            self.skipped,
        )
        try:
            if _text_size(source, compressed) >= CHUNKED_BYTES:
                # A long log: parsed in chunks of rows into its arrays (the frame of the whole
                # text would be several times their size); the same numbers as one parse.
                try:
                    self.long_lines = cols.chunked(pd, source, options)
                except MixedTime:  # an integer time column in some chunks only: one parse
                    if isinstance(source, io.BytesIO):
                        source.seek(0)
                    cols = _Columns(pos_c, tau_c, vel_c if has_vel else [], time_c, path, skipped)
                    cols.add(pd, pd.read_csv(source, low_memory=False, **options))
            else:
                # one dtype per column, no DtypeWarning on mixed chunks
                cols.add(pd, pd.read_csv(source, low_memory=False, **options))
        except (*GZIP_ERRORS, UnicodeDecodeError, ValueError, pd.errors.ParserError) as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise BadLog(f"{path}: not a readable CSV log ({first})") from err
        assert cols.pos is not None and cols.tau is not None
        t, t0, warnings, signals = self.times(cols.time_int, cols.time_float, cols.rows)
        raw = RawSamples(
            time=t,
            t0=t0,
            position=cols.pos,
            torque=cols.tau,
            velocity=cols.vel,
            warnings=warnings,
        )
        raw.signals = signals
        return raw, self.cmap.name

    def chunks(self) -> Iterator[tuple[int, tuple[np.ndarray | None, ...]]]:
        """(first row, (positions, torques, velocities or None, integer times or None, float
        times or None)) of every chunk of CHUNK_ROWS rows, in order: the numbers
        :meth:`read` gives (a chunk whose time column's kind differs from the others' raises
        MixedTime)."""
        import pandas as pd

        source = self.source
        if isinstance(source, io.BytesIO):
            source.seek(0)
        cols = self.new_columns()
        plain = {**self.options, "compression": None}
        try:
            with _lines(source, self.compressed, self.path) as (lines, guard):
                with pd.read_csv(lines, chunksize=CHUNK_ROWS, **plain) as reader:
                    for chunk in reader:
                        first = cols.converted
                        yield first, cols.convert(pd, chunk)
                self.long_lines = guard.dropped
        except (*GZIP_ERRORS, UnicodeDecodeError, ValueError, pd.errors.ParserError) as err:
            text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise BadLog(f"{self.path}: not a readable CSV log ({text})") from err

    def times(
        self, time_int: np.ndarray | None, time_float: np.ndarray | None, rows: int
    ) -> tuple[np.ndarray, float, list[str], dict[str, Any]]:
        """Times (s after the first), the first time, the warnings and the signals of a log
        whose time column was read as ``time_int`` or ``time_float`` (``rows`` rows)."""
        path, time_c, cmap, sample_time = self.path, self.time_c, self.cmap, self.sample_time
        time_unit, pos_c, tau_c, vel_c, has_vel = (
            self.time_unit,
            self.pos_c,
            self.tau_c,
            self.vel_c,
            self.has_vel,
        )
        warnings: list[str] = []
        unit_how = None
        if time_c is not None:
            t, t0, unit, unit_how = _time_column(
                time_int, time_c, time_float, cmap, time_unit, sample_time, path
            )
            if unit_how == "a sample index":
                warnings.append(
                    f"column {time_c!r} counts samples (0, 1, 2, ...): samples taken as "
                    f"{sample_time:g} s apart"
                )
            elif unit_how.startswith("steps of exactly 1"):
                warnings.append(
                    f"column {time_c!r} counts 0, 1, 2, ...: read as milliseconds (a 1 kHz log); "
                    "if it counts samples at another rate, give --sample-time"
                )
        else:
            assert sample_time is not None
            t = np.arange(rows) * float(sample_time)
            t0 = 0.0
            unit = None
            warnings.append(f"no time column: samples taken as {sample_time:g} s apart")
        if self.long_lines:
            warnings.append(
                f"{plural(self.long_lines, 'line')} over {LINE_BYTES // 2**20} MiB skipped: "
                "no row of a log is that long"
            )
        signals = {
            "layout": cmap.name,
            "time": time_c or "row number",
            "time_unit": None if unit_how is None else f"{unit} ({unit_how})",
            "position": f"columns {pos_c[0]} .. {pos_c[-1]}",
            "torque": f"columns {tau_c[0]} .. {tau_c[-1]}",
            "velocity": f"columns {vel_c[0]} .. {vel_c[-1]}" if has_vel else None,
        }
        return t, t0, warnings, signals


def csv_reader(
    path: str,
    joints: tuple[str, ...],
    sample_time: float | None,
    want_velocity: bool,
    columns: str | ColumnMap | None,
    time_unit: str,
) -> CsvReader:
    """The layout of the CSV log at ``path`` for ``joints`` (BadLog, BadOptions when the
    header does not give what the observer needs); ``time_unit``: ``auto`` (recognised) or
    one of s, ms, us, ns (see the module docstring)."""
    if time_unit not in TIME_UNITS:
        raise BadOptions(f"--time-unit must be one of {', '.join(TIME_UNITS)}, not {time_unit!r}")

    try:
        source = csv_source(path)
        names, delim, skipped = _header_line(source)
    except FileNotFoundError as err:
        raise BadLog(f"{path}: no such file") from err
    except OSError as err:
        raise BadLog(f"{path}: cannot read ({err.strerror or err})") from err
    except BadLog as err:
        raise BadLog(f"{path}: {err}") from err
    have = set(names)
    if isinstance(columns, str):
        cmap = parse_column_map(columns)
    elif columns is not None:
        cmap = columns
    elif "timestamp" in have and "actual_q_0" in have:
        cmap = RTDE
    else:
        cmap = INTERFACE
    pos_c = cmap.columns(cmap.pos, joints)
    tau_c = cmap.columns(cmap.tau, joints)
    vel_c = cmap.columns(cmap.vel, joints) if cmap.vel else []
    has_vel = bool(vel_c) and all(c in have for c in vel_c)
    time_c = cmap.time if cmap.time and cmap.time in have else None
    twice = _duplicates(names, [cmap.time or ""] + pos_c + tau_c + vel_c)
    if twice:
        raise BadLog(
            f"{path}: column {shown(twice[0])} appears {names.count(twice[0])} times in the "
            "header; rename the copies so that each column is named once"
        )
    for c in pos_c + tau_c:
        if c not in have:
            listed = ", ".join(
                n if n.isprintable() and len(n) <= 40 else shown(n, 40) for n in names[:12]
            )
            listed += ", ..." if len(names) > 12 else ""
            hint = (
                " (an RTDE log needs target_moment_<i>, the commanded torques)"
                if cmap is RTDE
                else " (other layouts: --columns, see tdofdi inspect --help)"
            )
            raise BadLog(f"{path}: no column {c!r} for a {cmap.name} log (columns: {listed}){hint}")
    if cmap.time and time_c is None and sample_time is None:
        raise BadLog(
            f"{path}: no column {cmap.time!r} (give --sample-time to read a log without one)"
        )
    if want_velocity and vel_c and not has_vel:
        missing = next(c for c in vel_c if c not in have)
        raise BadLog(f"{path}: --velocity logged, but there is no column {missing!r}")
    wanted = ([time_c] if time_c else []) + pos_c + tau_c + (vel_c if has_vel else [])
    wanted_set = set(wanted)
    if isinstance(source, io.BytesIO):
        source.seek(0)
    compressed = _is_gzip(source)
    # usecols costs pandas' C parser a third more time but halves its peak memory: parse every
    # column when all are wanted and the text is small (1-hour 7-joint log: 0.9 vs 1.8 GB).
    whole = have <= wanted_set and _text_size(source, compressed) < _WHOLE_PARSE_BYTES
    options: dict[str, Any] = dict(
        sep=delim,
        compression="gzip" if compressed else None,
        # Header names are matched stripped (``time, pos.j1`` works) without the cost of
        # skipinitialspace on every field; the number parser skips leading blanks itself.
        usecols=None if whole else (lambda c: c.strip() in wanted_set),
        index_col=False,  # a trailing delimiter never makes the first column an index
        engine="c",
        skiprows=skipped,  # blank and # comment lines before the header
        encoding="utf-8-sig",
    )
    return CsvReader(
        path=path,
        source=source,
        compressed=compressed,
        options=options,
        cmap=cmap,
        pos_c=pos_c,
        tau_c=tau_c,
        vel_c=vel_c,
        has_vel=has_vel,
        time_c=time_c,
        skipped=skipped,
        sample_time=sample_time,
        time_unit=time_unit,
    )


def _time_column(
    ints: np.ndarray | None,
    col: str,
    as_float: np.ndarray | None,
    cmap: ColumnMap,
    option: str,
    sample_time: float | None,
    path: str,
) -> tuple[np.ndarray, float, str | None, str]:
    """Times (s after the first), the first time (s), the unit and how it was decided.
    ``as_float``: the column as numbers, or None for an integer column (``ints``, int64)."""
    named = cmap.time_unit
    if option != "auto":
        if named is not None and named != option:
            raise BadOptions(
                f"--time-unit {option} and --columns time_unit={named} disagree; give one"
            )
        named = option
    base: float
    # (piece by piece, and ``as_float`` overwritten with the times: a long log's time base
    # holds one array of its length here)
    if as_float is None:
        assert ints is not None
        raw_i = ints
        base = min((int(raw_i[s].min()) for s in spans(len(raw_i))), default=0)
        values = log_zeros(len(raw_i))
        for s in spans(len(raw_i)):
            values[s] = raw_i[s] - base  # exact differences of epoch integers
        whole = True
    else:
        finite, low, whole = 0, np.inf, True
        for s in spans(len(as_float)):
            x = as_float[s]
            x = x[np.isfinite(x)]
            if x.size:
                finite += x.size
                low = min(low, float(x.min()))
                whole = whole and bool(np.all(x == np.rint(x)))
        base = low if finite else 0.0
        whole = whole and finite > 1
        values = as_float if as_float.flags.writeable else log_zeros(len(as_float))
        for s in spans(len(values)):
            np.subtract(as_float[s], base, out=values[s])
    how = "named" if named is not None else "recognised"
    if named is not None:
        unit: str | None = named
    elif whole:
        unit = time_unit_of(values, base)
    else:
        unit = "s"
    counter = whole and abs(base) < 1 and _counts(values)
    if counter and named is None and sample_time is not None:
        # 0, 1, 2, ... with --sample-time: a sample index (the Kinova Gen3 recordings)
        for s in spans(len(values)):
            values[s] *= float(sample_time)
        return values, 0.0, "samples", "a sample index"
    if unit is None:  # no unit gives a plausible period: seconds, refused below
        unit = "s"
        how = "no unit gives a plausible period"
    elif counter and named is None:
        how = "steps of exactly 1: milliseconds, or a sample index at 1 kHz"
    scale = _UNITS[unit]
    t = values
    for s in spans(len(t)):
        t[s] *= scale
    steps = diffs(t, finite=True, positive=True)
    n = count(steps)
    period = median(steps, n) if n else float("nan")
    if n and not (np.isfinite(period) and period < _PERIOD_RANGE[1]):
        looks = _unit_for_step(period / scale)
        hint = (
            f"the numbers look like {looks}: --time-unit {looks}"
            if looks not in (None, unit)
            else "give --time-unit, or --sample-time"
        )
        raise BadLog(
            f"{path}: column {col!r} read as {unit} puts samples {period:g} s apart (a period "
            f"of a second or more); {hint}"
        )
    return t, float(base) * scale, unit, how
