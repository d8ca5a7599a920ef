"""Small helpers the commands share: stderr messages, quiet mode, output files."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from tdofdi_cli.errors import BadOptions


def quiet() -> bool:
    ctx = click.get_current_context(silent=True)
    return bool(ctx and ctx.find_root().meta.get("tdofdi.quiet"))


def warn(message: str) -> None:
    """A warning line on stderr (silenced by --quiet)."""
    if not quiet():
        click.echo(f"tdofdi: warning: {message}", err=True)


def note(message: str) -> None:
    """An informational line on stderr (silenced by --quiet)."""
    if not quiet():
        click.echo(f"tdofdi: {message}", err=True)


def show_progress() -> bool:
    """Progress bars only on a terminal, never under --quiet."""
    return not quiet() and sys.stderr.isatty()


@contextmanager
def output_file(path: str | None, force: bool = True, binary: bool = False) -> Iterator:
    """Write to ``path`` atomically (a temporary file renamed at the end), or to stdout.

    With ``force=False`` an existing file is refused. A failed command leaves no partial file
    and never clobbers what was there.
    """
    if path is None or path == "-":
        yield sys.stdout.buffer if binary else sys.stdout
        return
    target = Path(path)
    if not force and target.exists():
        raise BadOptions(f"{path} exists; use --force to overwrite it")
    if target.parent and not target.parent.exists():
        raise BadOptions(f"cannot write {path}: folder {target.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "wb" if binary else "w", encoding=None if binary else "utf-8") as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 is not what a user expects
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def progress(items: list, label: str) -> Iterator:
    """A progress bar on stderr over ``items`` on a terminal; the bare items otherwise."""
    if show_progress() and len(items) > 1:
        with click.progressbar(items, label=label, file=sys.stderr) as bar:
            yield bar
    else:
        yield items
