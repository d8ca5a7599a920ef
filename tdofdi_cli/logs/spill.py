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
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from typing import IO

import numpy as np

Chunk = tuple[int, np.ndarray, np.ndarray, np.ndarray | None]

# Rows handed back at a time (the CSV reader's chunk is of the same order).
READ_ROWS = 32768


def spill_budget() -> int:
    """Bytes a spill may take: half the temporary folder's free space."""
    try:
        return shutil.disk_usage(tempfile.gettempdir()).free // 2
    except OSError:
        return 0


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
