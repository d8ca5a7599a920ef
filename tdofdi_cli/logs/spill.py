"""A streamed log's raw values kept on disk by its first pass, so that it is parsed once.

The first pass over a long log (:mod:`.stream`) parses every row to fix the time base; a
:class:`Spill` keeps the rows' positions, torques (and velocities) it parsed, as float64 in
an anonymous temporary file (``tempfile.TemporaryFile``: unlinked at once, gone when the
process ends, however it ends), and hands them back to the second pass chunk after chunk
(:meth:`Spill.chunks`, the :class:`.stream.RawRows` protocol), bit for bit the values
parsed. The file's pages are the page cache's, not the process's: memory does not grow with
the log.

A spill takes at most half the temporary folder's free space (:func:`spill_budget`); a log
that needs more, or a disk that fails, is parsed again by the second pass instead (slower,
the same values).

Arrays of a long log's length are mapped from a sparse temporary file the same way
(:func:`paged_zeros`, :class:`Column`): a streamed log's stamps, grid and times, its
readings, the event windows of :mod:`tdofdi_cli.blocks`. :func:`release` hands the pages a
pass has read or written back to the page cache, and :func:`tidy` those of every such array
alive (:func:`.pieces.spans` calls it as its pieces pass): a pass over them keeps a few
pieces in memory, whatever the log's length.
"""

from __future__ import annotations

import mmap
import shutil
import tempfile
import weakref
from collections.abc import Iterator
from typing import IO

import numpy as np
from numpy.typing import DTypeLike

Chunk = tuple[int, np.ndarray, np.ndarray, np.ndarray | None]

# Rows handed back at a time (the CSV reader's chunk is of the same order).
READ_ROWS = 32768


def spill_budget() -> int:
    """Bytes a spill or a file-backed map may take: half the temporary folder's free space,
    less what the maps alive may come to take (:func:`mapped_bytes`). A page written to a
    map whose disk is full ends the process (SIGBUS): what the maps may take is held within
    half the folder's free space before any is written, and a second run sharing the folder
    has the other half."""
    try:
        free = shutil.disk_usage(tempfile.gettempdir()).free
    except OSError:
        return 0
    return max(0, free // 2 - mapped_bytes())


# The file-backed maps alive (:func:`paged_zeros`, :class:`Column`), whose pages
# :func:`tidy` lets go.
_MAPS: weakref.WeakSet[mmap.mmap] = weakref.WeakSet()


def mapped_bytes() -> int:
    """Bytes of the file-backed maps alive: what their files may come to take on disk."""
    return sum(len(m) for m in list(_MAPS) if not m.closed)


def paged_zeros(shape: tuple[int, ...], dtype: DTypeLike = float) -> np.ndarray:
    """Zeros of ``shape`` mapped from a sparse anonymous temporary file: rows of a long log
    written here take disk only where written, and their pages are the page cache's once
    :func:`release` (or :func:`tidy`) lets the process's copies go. :func:`lazy_zeros`
    when the array would take more than :func:`spill_budget` or the temporary folder
    fails."""
    dt = np.dtype(dtype)
    count = int(np.prod(shape))
    size = max(count * dt.itemsize, 1)
    if size <= spill_budget():
        try:
            with tempfile.TemporaryFile(prefix="tdofdi-paged-") as f:
                f.truncate(size)
                return _mapped(f, dt, count).reshape(shape)
        except (OSError, ValueError):
            pass
    return lazy_zeros(shape, dt)


# Values from which an array of a log's length is file-backed (:func:`log_zeros`): below,
# the arrays of a log's time base take some 25 MB at most, and a file's page faults cost
# more than they save (4 % of detect on a 600k-sample log, measured).
PAGED_FROM = 1 << 20


def log_zeros(shape: int | tuple[int, ...], dtype: DTypeLike = float) -> np.ndarray:
    """Zeros for an array of a log's length (time base, masks, grid, times):
    :func:`paged_zeros` from :data:`PAGED_FROM` values on, so that a long log's arrays are
    the page cache's, not the process's (passes over them in pieces, :func:`tidy`);
    ``np.zeros`` below."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    if int(np.prod(shape)) >= PAGED_FROM:
        return paged_zeros(shape, dtype)
    return np.zeros(shape, dtype=dtype)


def lazy_zeros(shape: tuple[int, ...], dtype: DTypeLike = float) -> np.ndarray:
    """An array of zeros whose pages take memory only once written: an anonymous memory map
    (``np.zeros`` may take a log-sized block from the heap and clear it, which makes it
    resident). Written pages stay the process's (:func:`release` unmaps them, the memory
    stays taken): :func:`paged_zeros` where the disk has room."""
    dt = np.dtype(dtype)
    count = int(np.prod(shape))
    buf = mmap.mmap(-1, max(count * dt.itemsize, 1))
    return np.frombuffer(buf, dtype=dt, count=count).reshape(shape)


def temporary_file(owner: object, prefix: str) -> tuple[IO[bytes], weakref.finalize]:
    """An anonymous temporary file for ``owner``, and what closes it: called by the owner
    when done with it (and on its error paths), else when the owner is let go or the
    process exits. A temporary file is never left to the garbage collector, which would
    say so on stderr ("unclosed file")."""
    f = tempfile.TemporaryFile(prefix=prefix)
    return f, weakref.finalize(owner, f.close)


def _mapped(f: IO[bytes], dt: np.dtype, count: int) -> np.ndarray:
    """``count`` values of ``dt`` mapped (shared, writable) from the file ``f``."""
    buf = mmap.mmap(f.fileno(), max(count * dt.itemsize, 1))
    _MAPS.add(buf)
    return np.frombuffer(buf, dtype=dt, count=count)


class Column:
    """A log-long column (or rows of ``width`` values) appended piece by piece (:meth:`add`)
    into a temporary file, and mapped as one array (:meth:`array`): a streamed log's stamps
    and usable-row flags, whose length is known only at the end of the first pass. Held in
    memory (and joined) when the temporary folder has no room or fails."""

    def __init__(self, dtype: DTypeLike, width: int | None = None) -> None:
        self.dtype = np.dtype(dtype)
        self.width = width
        self.n = 0
        self.file: IO[bytes] | None = None
        self._closing: weakref.finalize | None = None
        self.parts: list[np.ndarray] = []
        try:
            self.file, self._closing = temporary_file(self, "tdofdi-column-")
        except OSError:
            pass

    @property
    def row_bytes(self) -> int:
        return self.dtype.itemsize * (self.width or 1)

    def add(self, x: np.ndarray) -> None:
        x = np.ascontiguousarray(x, dtype=self.dtype)
        if self.file is not None:
            try:
                if (self.n + len(x)) * self.row_bytes > spill_budget():
                    raise OSError("the column is over its budget")
                self.file.seek(0, 2)
                self.file.write(x.tobytes())
            except OSError:
                self._to_memory()
        if self.file is None:
            self.parts.append(x.copy())
        self.n += len(x)

    def _shape(self, n: int) -> tuple[int, ...]:
        return (n,) if self.width is None else (n, self.width)

    def _to_memory(self) -> None:
        """The values written so far back from the file, which is given up."""
        assert self.file is not None
        self.file.seek(0)
        data = np.frombuffer(self.file.read(), dtype=self.dtype)
        self.parts = [data.reshape(self._shape(len(data) // (self.width or 1))).copy()]
        self._close_file()

    def array(self) -> np.ndarray:
        """The values added, one writable array (mapped from the file: what it holds now)."""
        if self.file is not None and self.n:
            try:
                self.file.flush()
                count = self.n * (self.width or 1)
                return _mapped(self.file, self.dtype, count).reshape(self._shape(self.n))
            except (OSError, ValueError):
                self._to_memory()
        out = np.empty(self._shape(self.n), dtype=self.dtype)
        at = 0
        self.parts.reverse()
        while self.parts:  # each part let go once copied: the memory of one copy
            p = self.parts.pop()
            out[at : at + len(p)] = p
            at += len(p)
        self.parts = [out]
        return out

    def close(self) -> None:
        """The file given up (arrays mapped from it keep their values)."""
        self._close_file()
        self.parts = []

    def _close_file(self) -> None:
        if self._closing is not None:
            self._closing()
        self.file = self._closing = None


def _map_of(a: object) -> object:
    """The memory map an array's values are in (or what else holds them)."""
    while isinstance(a, np.ndarray):
        a = a.base
    return a.obj if isinstance(a, memoryview) else a


def paged(a: np.ndarray) -> bool:
    """Whether ``a`` is file-backed (:func:`paged_zeros`, :class:`Column`)."""
    m = _map_of(a)
    return isinstance(m, mmap.mmap) and m in _MAPS


def release(*arrays: np.ndarray | None) -> None:
    """Let the process's copies of the pages of memory-mapped arrays (:func:`paged_zeros`,
    :func:`lazy_zeros`) go: the values stay in the mapping (a file's in the page cache),
    and a later read brings them back. Nothing for other arrays."""
    for a in arrays:
        x = _map_of(a)
        if isinstance(x, mmap.mmap):
            _let_go(x)


def tidy() -> None:
    """Let go of the process's copies of the pages of every file-backed array alive
    (:func:`release`): their values stay in the page cache and on disk."""
    for buf in list(_MAPS):
        _let_go(buf)


def _let_go(buf: mmap.mmap) -> None:
    """``madvise(MADV_DONTNEED)`` on the whole map, where the system has it."""
    if hasattr(mmap, "MADV_DONTNEED"):
        try:
            buf.madvise(mmap.MADV_DONTNEED)
        except (OSError, ValueError):
            pass


class Spill:
    """Rows of positions, torques (and velocities), appended in order by :meth:`add`, read
    back by :meth:`chunks` once :attr:`complete`."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.file: IO[bytes] | None = None
        self._closing: weakref.finalize | None = None
        self.n = 0
        self.velocity = False
        self.rows = 0
        self.failed = False

    @property
    def width(self) -> int:
        return (3 if self.velocity else 2) * self.n

    @property
    def complete(self) -> bool:
        """Every row added is held (none was over the budget, the disk never failed)."""
        return self.file is not None and not self.failed

    def add(self, q: np.ndarray, u: np.ndarray, v: np.ndarray | None) -> None:
        """Append a chunk's rows; over the budget or on a disk error, give up (for good)."""
        if self.failed:
            return
        try:
            if self.file is None:
                self.n, self.velocity = q.shape[1], v is not None
                self.file, self._closing = temporary_file(self, "tdofdi-spill-")
            if (v is not None) != self.velocity or (self.rows + len(q)) * self.width * 8 > (
                self.budget
            ):
                raise OSError("the spill is over its budget")
            parts = [q, u] if v is None else [q, u, v]
            block = np.ascontiguousarray(np.hstack(parts), dtype=np.float64)
            self.file.seek(0, 2)
            self.file.write(block.tobytes())
            self.rows += len(block)
        except OSError:
            self.failed = True
            self.close()

    def close(self) -> None:
        """The file given up: the rows are read again from the log (:attr:`complete` no
        more)."""
        if self._closing is not None:
            self._closing()
        self._closing = None
        self.failed = True

    def chunks(self) -> Iterator[Chunk]:
        """(first row, positions, torques, velocities or None) of the rows added, in order."""
        assert self.complete and self.file is not None
        self.file.flush()
        n, w = self.n, self.width
        for r0 in range(0, self.rows, READ_ROWS):
            rows = min(READ_ROWS, self.rows - r0)
            self.file.seek(r0 * w * 8)  # each read seeks: readers may interleave
            data = self.file.read(rows * w * 8)
            if len(data) != rows * w * 8:
                raise OSError("the spill file is shorter than what was written to it")
            buf = np.frombuffer(data).reshape(rows, w)  # read-only: copied where kept
            yield r0, buf[:, :n], buf[:, n : 2 * n], buf[:, 2 * n :] if self.velocity else None
