"""Inputs that are not plain files: stdin (``-``), pipes (``<(cat log)``, ``/dev/stdin`` in a
pipe), named FIFOs.

Such an input can be read only once, so its bytes are read into memory the first time any
reader asks (format sniffing, the header, the data all see the same bytes) and kept until the
command ends (:func:`forget`). A named FIFO that nobody writes into is an error after
:data:`FIFO_WAIT_S` seconds, never a hang; with a writer it is read to the end. Devices (a
terminal, ``/dev/zero``) are refused: they are not logs.
"""

from __future__ import annotations

import os
import select
import stat
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager

from tdofdi_cli.errors import BadLog
from tdofdi_cli.files import held_signals

FIFO_WAIT_S = 5.0  # how long a named FIFO may have no writer before it is an error

_CACHE: dict[str, bytes] = {}


def forget() -> None:
    """A new command starts: streams are read afresh (the CLI calls this)."""
    _CACHE.clear()


def is_stream(path: str) -> bool:
    """``-``, a pipe, a FIFO or a socket: read once, into memory."""
    if path == "-":
        return True
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        raise BadLog(f"{path}: a device, not a log file")
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)


def stream_bytes(path: str) -> bytes:
    """The whole content of the stream ``path``, read once per command."""
    if path not in _CACHE:
        _CACHE[path] = _read_stdin() if path == "-" else _read_fifo(path)
    return _CACHE[path]


def _read_stdin() -> bytes:
    if sys.stdin is None:
        raise BadLog("-: stdin is closed")
    try:
        return sys.stdin.buffer.read()
    except OSError as err:
        raise BadLog(f"-: cannot read stdin ({err.strerror or err})") from err


def _read_fifo(path: str) -> bytes:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # never blocks, writer or not
    except OSError as err:
        raise BadLog(f"{path}: cannot read ({err.strerror or err})") from err
    chunks: list[bytes] = []
    poll = select.poll()
    poll.register(fd, select.POLLIN)
    waited_since = time.monotonic()
    try:
        while True:
            events = poll.poll(100)
            try:
                data = os.read(fd, 1 << 20)
            except BlockingIOError:  # a writer is there, nothing written yet
                continue
            if data:
                chunks.append(data)
                continue
            hung_up = any(ev & select.POLLHUP for _, ev in events)
            if chunks or hung_up:
                break  # the end of the stream
            if time.monotonic() - waited_since > FIFO_WAIT_S:
                raise BadLog(
                    f"{path}: nothing is writing into this FIFO (waited {FIFO_WAIT_S:g} s)"
                )
    except OSError as err:
        raise BadLog(f"{path}: cannot read ({err.strerror or err})") from err
    finally:
        os.close(fd)
    return b"".join(chunks)


@contextmanager
def as_file(path: str, suffix: str = "") -> Iterator[str]:
    """A path of a regular file with the stream's bytes (readers that need a real file: ROS 1
    bags, SQLite); a regular file's own path otherwise."""
    if not is_stream(path):
        yield path
        return
    tmp: str | None = None
    try:
        with held_signals():
            fd, tmp = tempfile.mkstemp(prefix="tdofdi-", suffix=suffix)
        with os.fdopen(fd, "wb") as fh:
            fh.write(stream_bytes(path))
        yield tmp
    finally:
        if tmp is not None:
            os.unlink(tmp)
