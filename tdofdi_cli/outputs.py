"""Writing output files without damaging anything: the one place every writer goes through.

- :func:`check_outputs` is the guard "outputs never overwrite inputs": every output of a command
  is compared with every input (logs, every file of a bag folder, thresholds, URDF, settings
  file) by resolved path and by inode (``st_dev``/``st_ino``, so hard links and symlinks count),
  and with the other outputs; writing into an input bag folder is refused too.
- :func:`open_output` writes a regular file (or a new name) into a short-named temporary sibling
  renamed into place at the end, so a failed command leaves no partial file and never clobbers
  what was there; a character or block device, FIFO or socket (``/dev/null``, ``/dev/stdout``,
  ``>(cmd)``) is written into directly, never replaced by a regular file.
- Every failure to write is an :class:`~tdofdi_cli.errors.OutputError` naming the user's path
  and the cause (a folder, a read-only folder, no space left), never the temporary name.
"""

from __future__ import annotations

import errno
import os
import stat
import sys
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from tdofdi_cli.errors import BadOptions, OutputError
from tdofdi_cli.files import held_signals

STDOUT = ("-", None)


@dataclass(frozen=True)
class _Id:
    """What identifies a file on disk: its resolved path and, when it exists, its inode."""

    path: str
    inode: tuple[int, int] | None
    folder: bool
    label: str = "an input of this command"


# An input: a path, or (what it is, path), e.g. ("one of the logs", "a.mcap").
Input = str | None | tuple[str, str | None]


def _identify(path: str, label: str = "an input of this command") -> _Id:
    real = os.path.realpath(path)
    try:
        st = os.stat(real)
    except OSError:
        return _Id(real, None, False, label)
    return _Id(real, (st.st_dev, st.st_ino), stat.S_ISDIR(st.st_mode), label)


def input_files(paths: Iterable[Input]) -> list[_Id]:
    """The files behind ``paths`` (a folder, e.g. a ROS 2 bag, stands for itself and every file
    in it; a bag, named by its folder or its metadata.yaml, also for every file its
    metadata.yaml names, wherever that is); ``-`` and ``None`` are left out (nothing there can
    be overwritten)."""
    out: list[_Id] = []
    for item in paths:
        label, p = item if isinstance(item, tuple) else ("an input of this command", item)
        if p in STDOUT or p is None:
            continue
        ident = _identify(str(p), label)
        bag = _bag_folder(ident)
        if bag is not None and bag != ident.path:
            ident = _identify(bag, label)  # metadata.yaml: the bag is its folder
        out.append(ident)
        if ident.folder:
            for root, _, files in os.walk(ident.path):
                out.extend(_identify(os.path.join(root, f), label) for f in files)
        if bag is not None:
            out.extend(_identify(str(f), label) for f in _named_by_bag(bag))
    return out


def _bag_folder(ident: _Id) -> str | None:
    """The folder of the ROS 2 bag ``ident`` is (the folder, or its metadata.yaml), if any."""
    if ident.folder:
        return ident.path if os.path.isfile(os.path.join(ident.path, "metadata.yaml")) else None
    if os.path.basename(ident.path) == "metadata.yaml" and ident.inode is not None:
        return os.path.dirname(ident.path)
    return None


def _named_by_bag(folder: str) -> list[Path]:
    """The files the bag's metadata.yaml names; none when it cannot be read as one (reading
    the log then says why). Only a regular file is read: a device or FIFO there could hang."""
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.logs.bags import bag_metadata, named_files

    meta_path = os.path.join(folder, "metadata.yaml")
    try:
        if not stat.S_ISREG(os.stat(meta_path).st_mode):
            return []
        return named_files(Path(folder), bag_metadata(Path(folder)))
    except (OSError, TdofdiError):
        return []


def _same(a: _Id, b: _Id) -> bool:
    return a.path == b.path or (a.inode is not None and a.inode == b.inode)


def check_outputs(
    outputs: Mapping[str, str | None] | Iterable[tuple[str, str | None]],
    inputs: Iterable[Input],
) -> None:
    """Refuse, before any work is done, an output that is one of the inputs (or inside an
    input folder) or that two outputs are the same file. ``outputs`` maps an option name
    (``-o``, ``--plot``; or (option, path) pairs) to its path (``None``/``-``: not written, or
    stdout)."""
    ins = input_files(inputs)
    folders = [i for i in ins if i.folder]
    seen: list[tuple[str, _Id]] = []
    pairs = outputs.items() if isinstance(outputs, Mapping) else outputs
    for option, path in pairs:
        if path in STDOUT or path is None:
            continue
        check_name(path)
        if is_device(path):
            continue
        if not os.path.isdir(path):
            output_folder(path)  # a missing folder, a dangling link: said before any work
        out = _identify(path)
        for i in ins:
            if _same(out, i):
                raise BadOptions(f"{option} {path} is {i.label}; not overwriting it")
        for f in folders:
            if out.path.startswith(f.path.rstrip(os.sep) + os.sep):
                raise BadOptions(
                    f"{option} {path} is inside {f.label}, the folder {f.path}; not writing there"
                )
        for other, o in seen:
            if _same(out, o):
                raise BadOptions(f"{option} and {other} are the same file {path}; give two names")
        seen.append((option, out))


def check_name(path: str | os.PathLike[str]) -> None:
    """Refuse an output name the filesystem cannot hold: a component longer than its folder's
    NAME_MAX (255 bytes on most), or the whole path longer than PATH_MAX. Said before any work,
    as the cause, not as the operating system's error half-way."""
    shown = os.fspath(path)
    if len(shown) > 160:  # the cause must stay on the line
        shown = f"{shown[:80]}...{shown[-60:]} ({len(shown)} characters)"
    raw = os.fsencode(path)
    folder = os.path.dirname(os.path.abspath(raw)) or b"/"
    while not os.path.isdir(folder) and folder != os.path.dirname(folder):
        folder = os.path.dirname(folder)  # the nearest folder that exists says the limit
    name_max, path_max = _limit(folder, "PC_NAME_MAX", 255), _limit(folder, "PC_PATH_MAX", 4096)
    for part in raw.split(b"/"):
        if len(part) > name_max:
            raise OutputError(
                f"cannot write {shown}: the file name is too long ({len(part)} bytes in one "
                f"name; the filesystem holds {name_max})"
            )
    if len(os.path.abspath(raw)) >= path_max:
        raise OutputError(
            f"cannot write {shown}: the path is too long ({len(os.path.abspath(raw))} bytes; "
            f"the limit is {path_max})"
        )


def output_folder(path: str | os.PathLike[str]) -> Path:
    """The folder the regular-file output ``path`` is written into (through a symbolic link,
    its target's); OutputError when there is none, naming a dangling link as one."""
    shown = os.fspath(path)
    target = Path(os.path.realpath(path))
    if target.parent.is_dir():
        return target.parent
    if os.path.islink(path):
        raise OutputError(
            f"cannot write {shown}: it is a dangling symbolic link (to {os.readlink(path)}), "
            f"and the folder {target.parent} it points into does not exist"
        )
    raise OutputError(f"cannot write {shown}: folder {Path(shown).parent} does not exist")


def _limit(folder: bytes, name: str, fallback: int) -> int:
    try:
        return int(os.pathconf(folder, name))
    except (OSError, ValueError):
        return fallback


def is_device(path: str) -> bool:
    """A character or block device, FIFO or socket (written into, never replaced)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def why(err: OSError) -> str:
    """The cause of an OS error in words (no temporary names, no errno numbers)."""
    if err.errno in (errno.EACCES, errno.EPERM):
        return "permission denied (the folder or file is read-only)"
    if err.errno == errno.EROFS:
        return "read-only file system"
    if err.errno == errno.ENOSPC:
        return "no space left on the device"
    if err.errno == errno.ENAMETOOLONG:
        return "the file name is too long"
    if err.errno == errno.ENXIO:
        return "no process is reading it"
    return (err.strerror or str(err)).lower()


def os_error(err: OSError) -> str:
    """An OS error that no caller put in words, as one: the file and the cause."""
    if err.filename is None:
        return why(err)
    name = err.filename
    return f"{os.fsdecode(name) if isinstance(name, (str, bytes)) else name}: {why(err)}"


@contextmanager
def open_output(
    path: str | None,
    *,
    force: bool = True,
    binary: bool = False,
) -> Iterator[IO[Any]]:
    """A file object to write ``path`` with (``None`` or ``-``: stdout).

    With ``force=False`` an existing file is refused (BadOptions). The command has checked the
    output against its inputs before (:func:`check_outputs`). Failures are OutputError naming
    ``path``.
    """
    if path in STDOUT or path is None:
        with _stdout(binary) as out:
            yield out
        return
    check_name(path)
    target = Path(os.path.realpath(path))  # through a symlink: the link stays a link
    if is_device(path):
        with _direct(path, binary) as out:
            yield out
        return
    if target.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder (give a file name)")
    if not force and (target.exists() or Path(path).is_symlink()):
        raise BadOptions(f"{path} exists; use --force to overwrite it")
    folder = output_folder(path)
    tmp: str | None = None
    try:
        # a short temporary name: a legal long target name must not overflow NAME_MAX
        with held_signals():
            fd, tmp = tempfile.mkstemp(prefix=".tdofdi-", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 is not what a user expects
        os.replace(tmp, target)
    except OSError as err:
        raise OutputError(f"cannot write {path}: {why(err)}") from err
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


@contextmanager
def _direct(path: str, binary: bool) -> Iterator[IO[Any]]:
    """Write into a device, FIFO or socket in place. A FIFO nobody reads is an error, not a
    hang (opened non-blocking first)."""
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISSOCK(mode):
            raise OutputError(f"cannot write {path}: it is a socket")
        flags = os.O_WRONLY | (os.O_NONBLOCK if stat.S_ISFIFO(mode) else 0)
        fd = os.open(path, flags)
        if stat.S_ISFIFO(mode):
            os.set_blocking(fd, True)
        fh = os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8")
    except OSError as err:
        raise OutputError(f"cannot write {path}: {why(err)}") from err
    try:
        with fh:
            yield fh
    except BrokenPipeError as err:
        raise OutputError(f"cannot write {path}: the reader closed it") from err
    except OSError as err:
        raise OutputError(f"cannot write {path}: {why(err)}") from err


@contextmanager
def _stdout(binary: bool) -> Iterator[IO[Any]]:
    out = sys.stdout
    if out is None:
        raise OutputError("cannot write to stdout: it is closed")
    stream: IO[Any] = out.buffer if binary else out
    try:
        yield stream
        stream.flush()
    except BrokenPipeError:
        raise
    except OSError as err:
        raise OutputError(f"cannot write to stdout: {why(err)}") from err


def write_device(path: str, data_file: str) -> None:
    """Copy the finished file ``data_file`` into the device/FIFO ``path`` (writers that need a
    real file to build their output stage it, then copy it here)."""
    import shutil

    with open(data_file, "rb") as src:
        with _direct(path, binary=True) as fh:
            shutil.copyfileobj(src, fh)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
