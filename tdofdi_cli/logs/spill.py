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

Arrays of a long log's shape that hold some rows only (a streamed log's readings, the event
windows of :mod:`tdofdi_cli.blocks`) are mapped from a sparse temporary file the same way
(:func:`paged_zeros`); :func:`release` hands the pages a pass has read or written back to
the page cache.
"""

from __future__ import annotations

import mmap
import shutil
import tempfile
from collections.abc import Iterator
from typing import IO

import numpy as np

from tdofdi_cli.logs.types import lazy_zeros

Chunk = tuple[int, np.ndarray, np.ndarray, np.ndarray | None]

# Rows handed back at a time (the CSV reader's chunk is of the same order).
READ_ROWS = 32768


def spill_budget() -> int:
    """Bytes a spill may take: half the temporary folder's free space."""
    try:
        return shutil.disk_usage(tempfile.gettempdir()).free // 2
    except OSError:
        return 0


def paged_zeros(shape: tuple[int, ...], dtype: type | np.dtype = float) -> np.ndarray:
    """Zeros of ``shape`` mapped from a sparse anonymous temporary file: rows of a long log
    written here (a streamed log's readings, the event windows of :mod:`tdofdi_cli.blocks`)
    take disk only where written, and their pages are the page cache's once
    :func:`release` lets the process's copies go. :func:`lazy_zeros` when the array would
    take more than :func:`spill_budget` (written pages on a disk that fills would end the
    process) or the temporary folder fails."""
    dt = np.dtype(dtype)
    count = int(np.prod(shape))
    size = max(count * dt.itemsize, 1)
    if size <= spill_budget():
        try:
            with tempfile.TemporaryFile() as f:
                f.truncate(size)
                buf = mmap.mmap(f.fileno(), size)
            return np.frombuffer(buf, dtype=dt, count=count).reshape(shape)
        except (OSError, ValueError):
            pass
    return lazy_zeros(shape, dt)


def release(*arrays: np.ndarray | None) -> None:
    """Let the process's copies of the pages of memory-mapped arrays (:func:`paged_zeros`,
    :func:`lazy_zeros`) go: the values stay in the mapping (a file's in the page cache),
    and a later read brings them back. Nothing for other arrays."""
    for a in arrays:
        x: object = a
        while isinstance(x, np.ndarray):
            x = x.base
        if isinstance(x, memoryview):
            x = x.obj
        if isinstance(x, mmap.mmap):
            try:
                x.madvise(mmap.MADV_DONTNEED)
            except (OSError, ValueError):
                pass


class Spill:
    """Rows of positions, torques (and velocities), appended in order by :meth:`add`, read
    back by :meth:`chunks` once :attr:`complete`."""

    def __init__(self, budget: int) -> None:
        self.budget = budget
        self.file: IO[bytes] | None = None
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
                self.file = tempfile.TemporaryFile(prefix="tdofdi-spill-")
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
            if self.file is not None:
                self.file.close()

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
