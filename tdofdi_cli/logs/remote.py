"""Logs named by a URL (``s3://bucket/robot-7/2026-12-17.mcap``, ``gs://``, ``https://``,
``file://``, ...), read through fsspec.

A fleet's logs often live in an object store that the machines of a Dask cluster can all
reach, where a shared filesystem would otherwise be needed. Every protocol fsspec knows is
accepted; each needs its own implementation installed (s3fs for ``s3://``, gcsfs for
``gs://``, aiohttp for ``https://``), and fsspec itself comes with the ``dask`` extra.

The object is copied, block by block, to a temporary file next to the other temporary files
and read from there by the same readers as a local file (memory stays that of a local read:
MCAP and bag readers need random access, which an object store gives only at a request per
read), then deleted: at once, or for a long CSV log read block by block
(:mod:`tdofdi_cli.logs.stream`) when the log is done with. The log keeps its URL as its
name, in reports, warnings and errors. A ROS 2 bag folder cannot be named by a URL: copy the
folder, or name its ``.mcap`` or ``.db3`` file.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import tempfile
import weakref
from collections.abc import Callable
from dataclasses import fields, is_dataclass, replace
from typing import Any, TypeVar

from tdofdi_cli.errors import BadLog
from tdofdi_cli.files import held_signals

# RFC 3986 scheme followed by "://"; a Windows drive letter ("C:\\") has no "//".
_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")
_BLOCK = 1 << 22  # bytes per read from the store
T = TypeVar("T")
R = TypeVar("R")


def is_url(path: str) -> bool:
    """Whether ``path`` names a log by URL rather than a local path."""
    return bool(_URL.match(path))


def _suffix(url: str) -> str:
    """The URL's file suffixes (``.csv.gz``), without a query or fragment."""
    name = url.split("?", 1)[0].split("#", 1)[0].rstrip("/").rsplit("/", 1)[-1]
    dot = name.find(".")
    return name[dot:] if dot > 0 else ""


def local_copy(url: str) -> str:
    """The path of a new temporary local copy of the object at ``url``; the caller deletes it.

    Errors are one-line :class:`BadLog` messages that name the URL: fsspec missing, a
    protocol with no implementation installed, no such object, no access."""
    try:
        import fsspec
    except ImportError:
        raise BadLog(
            f"{url}: reading logs by URL needs fsspec (pip install 'tdofdi[dask]')"
        ) from None
    tmp: str | None = None
    try:
        with held_signals():
            fd, tmp = tempfile.mkstemp(prefix="tdofdi-url-", suffix=_suffix(url))
        try:
            with os.fdopen(fd, "wb") as dst, fsspec.open(url, "rb") as src:
                shutil.copyfileobj(src, dst, _BLOCK)
        except FileNotFoundError:
            raise BadLog(f"{url}: no such file") from None
        except IsADirectoryError:
            raise BadLog(f"{url}: a folder, not a log file") from None
        except (ImportError, ValueError) as err:  # unknown protocol, implementation missing
            raise BadLog(f"{url}: cannot read this URL ({_first_line(err)})") from None
        except OSError as err:
            raise BadLog(f"{url}: cannot read ({err.strerror or _first_line(err)})") from None
    except BaseException:
        if tmp is not None:
            _unlink(tmp)
        raise
    return tmp


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def url_aware(reader: Callable[..., R]) -> Callable[..., R]:
    """``reader(path, ...)`` that also takes a URL for ``path``: it then reads a local copy
    (:func:`local_copy`), and the copy's path is replaced by the URL in what it returns (a
    :class:`~tdofdi_cli.logs.types.JointLog`, or a description) and in its errors."""

    @functools.wraps(reader)
    def read(path: str, *args: Any, **kwargs: Any) -> R:
        if not is_url(path):
            return reader(path, *args, **kwargs)
        tmp = local_copy(path)
        try:
            out = reader(tmp, *args, **kwargs)
        except BadLog as err:
            _unlink(tmp)
            raise BadLog(renamed(str(err), tmp, path)) from None
        except BaseException:
            _unlink(tmp)
            raise
        if not (is_dataclass(out) and not isinstance(out, type)):
            _unlink(tmp)
            return renamed(out, tmp, path)
        changed = {f.name: renamed(getattr(out, f.name), tmp, path) for f in fields(out)}
        new = replace(out, **changed)
        if getattr(out, "source", None) is not None:
            # A streamed log reads its values from the copy later, block by block
            # (:class:`~tdofdi_cli.logs.stream.StreamedLog`): the copy lives as long as it.
            weakref.finalize(new, _unlink, tmp)
        else:
            _unlink(tmp)
        return new

    return read


def renamed(value: T, tmp: str, url: str) -> T:
    """``value`` (a string, or dicts, lists and tuples of them) with the temporary copy's path
    replaced by the URL, so that what the readers say names the log the user gave."""
    if isinstance(value, str):
        return value.replace(tmp, url)  # type: ignore[return-value]
    if isinstance(value, dict):
        return {k: renamed(v, tmp, url) for k, v in value.items()}  # type: ignore[return-value]
    if isinstance(value, (list, tuple)):
        return type(value)(renamed(v, tmp, url) for v in value)
    return value


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__
