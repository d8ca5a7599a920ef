"""The small files a command reads whole: settings, thresholds, URDF, a bag's metadata.

Each must be a regular file of at most :data:`MAX_BYTES`. A device (``/dev/zero`` is read
forever), a FIFO (which waits forever for a writer), a socket or a folder is refused by what
it is, also behind a symbolic link, and a dangling symbolic link as one; a file over the
limit is refused by its size before a byte is read. Logs are not read here: they may be
streams (``tdofdi_cli.logs.source``).
"""

from __future__ import annotations

import os
import signal
import stat
from collections.abc import Iterator
from contextlib import contextmanager

from tdofdi_cli.errors import TdofdiError

MAX_BYTES = 64 * 2**20  # the largest settings, thresholds or URDF file read


def kind(mode: int) -> str:
    """What a file of ``st_mode`` ``mode`` is, in words ("a FIFO", "a device"...)."""
    if stat.S_ISREG(mode):
        return "a file"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def not_a_file(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` is no regular file ("it does not exist", "it is a FIFO, not a file", "it
    is a dangling symbolic link (to X)"...), or None when it is one (links followed)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if os.path.islink(path):
            return f"it is a dangling symbolic link (to {os.readlink(path)})"
        return "it does not exist"
    except OSError as err:
        return str(err.strerror or err)
    if stat.S_ISREG(mode):
        return None
    return f"it is {kind(mode)}, not a file"


def check_file(path: str | os.PathLike[str], what: str, error: type[TdofdiError]) -> None:
    """Refuse ``path`` unless it is a regular file, naming ``what`` it should be and what it
    is instead."""
    problem = not_a_file(path)
    if problem is not None:
        raise error(f"cannot read {what} {os.fspath(path)}: {problem}")


def read_small(
    path: str | os.PathLike[str],
    what: str,
    error: type[TdofdiError],
    limit: int | None = None,
) -> bytes:
    """The bytes of the regular file ``path`` (a ``what``: "thresholds file", "URDF"...), of
    at most ``limit`` bytes (default :data:`MAX_BYTES`); ``error`` naming the path and the
    cause otherwise.

    The file is opened without blocking and checked again once open, so that a FIFO or a
    device put in its place in between is refused as well, never waited on or read."""
    limit = MAX_BYTES if limit is None else limit
    check_file(path, what, error)
    shown = os.fspath(path)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise error(f"cannot read {what} {shown}: {err.strerror or err}") from err
    with os.fdopen(fd, "rb") as fh:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"cannot read {what} {shown}: it is {kind(st.st_mode)}, not a file")
        if st.st_size > limit:
            size, most = _size(st.st_size), _size(limit)
            raise error(f"cannot read {what} {shown}: it is {size}, over the {most} limit")
        try:
            data = fh.read(limit + 1)
        except OSError as err:
            raise error(f"cannot read {what} {shown}: {err.strerror or err}") from err
    if len(data) > limit:  # it grew while read
        raise error(f"cannot read {what} {shown}: it is over the {_size(limit)} limit")
    return data


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


# The signals tdofdi turns into an interrupt (tdofdi_cli.cli.main): their cleanup is that of
# Ctrl-C.
INTERRUPTS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


@contextmanager
def held_signals() -> Iterator[None]:
    """Hold SIGINT, SIGTERM and SIGHUP for the block: one that comes meanwhile is delivered
    when it ends. A temporary file made and named in the block, inside a ``try`` whose
    ``finally`` removes it, is removed whenever a signal comes: before it exists, or after
    its name is known."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, INTERRUPTS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
