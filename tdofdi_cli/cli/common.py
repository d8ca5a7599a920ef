"""Small helpers the commands share: stderr messages, verbosity, output files."""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from typing import TYPE_CHECKING, Any

import click

if TYPE_CHECKING:
    from tdofdi_cli.settings import Settings


class _ClickHandler(logging.Handler):
    """Log records as ``tdofdi: message`` lines on the stderr of the moment (click's, so that
    a test runner that swaps the streams sees them)."""

    def emit(self, record: logging.LogRecord) -> None:
        click.echo(f"tdofdi: {self.format(record)}", err=True)


_HANDLER = _ClickHandler()


def set_verbosity(ctx: click.Context, verbose: int = 0, quiet: bool = False) -> None:
    """Record -v/-q (given on the group or a subcommand) and set the core's log level:
    warnings by default, info with -v, debug with -vv, errors only with -q."""
    root = ctx.find_root()
    if quiet:
        root.meta["tdofdi.quiet"] = True
    if verbose:
        root.meta["tdofdi.verbose"] = max(int(root.meta.get("tdofdi.verbose", 0)), verbose)
    level = (
        logging.ERROR
        if root.meta.get("tdofdi.quiet")
        else [logging.WARNING, logging.INFO, logging.DEBUG][
            min(int(root.meta.get("tdofdi.verbose", 0)), 2)
        ]
    )
    logger = logging.getLogger("tdofdi_cli")
    logger.setLevel(level)
    if _HANDLER not in logger.handlers:
        logger.addHandler(_HANDLER)
    logger.propagate = False


def verbosity(ctx: click.Context | None = None) -> int:
    """The -v count of the running command."""
    ctx = ctx or click.get_current_context(silent=True)
    return int(ctx.find_root().meta.get("tdofdi.verbose", 0)) if ctx else 0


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


def output_file(
    path: str | None, force: bool = True, binary: bool = False
) -> AbstractContextManager[Any]:
    """Write to ``path`` safely (:func:`tdofdi_cli.outputs.open_output`), or to stdout.

    With ``force=False`` an existing file is refused. A failed command leaves no partial file
    and never clobbers what was there; devices and FIFOs are written into, not replaced.
    """
    from tdofdi_cli.outputs import open_output

    return open_output(path, force=force, binary=binary)


def refuse_overwriting_inputs(
    outputs: Mapping[str, str | None] | Sequence[tuple[str, str | None]],
    settings: Any,
    logs: list[str],
    *files: tuple[str, str | None],
    thresholds: Any = None,
) -> None:
    """The guard "outputs never overwrite inputs" (:func:`tdofdi_cli.outputs.check_outputs`):
    every output against the command's ``logs``, other input ``files`` ((what, path) pairs),
    the settings' URDF and settings file and, with ``thresholds`` (loaded), the URDF they
    name when the command takes their model; and the outputs against each other. Call before
    any work."""
    from tdofdi_cli.outputs import check_outputs

    named: list[tuple[str, str | None]] = []
    if thresholds is not None:
        from tdofdi_cli.pipeline import with_thresholds_model

        named.append(
            ("the URDF the thresholds name", with_thresholds_model(settings, thresholds).urdf)
        )
    check_outputs(
        outputs,
        [
            *(("one of the logs", p) for p in logs),
            *files,
            ("the URDF", settings.urdf),
            ("the settings file", settings.config_path),
            *named,
        ],
    )


# The thresholds file calibrate writes and detect reads when neither the command line nor
# the settings file names one.
THRESHOLDS_FILE = "thresholds.json"


def thresholds_file(given: str | None, settings: Settings, use: str) -> str | None:
    """Which thresholds file a command uses, by what it does with it (``use``):

    - ``write`` (calibrate) and ``need`` (detect): the one given (-o, --thresholds), else the
      settings file's ``thresholds``, else :data:`THRESHOLDS_FILE`;
    - ``bounds`` (plot: bounds drawn when there are any): the one given, else the settings
      file's when it exists (a note says when it does not), else none;
    - ``given`` (residuals: the residuals of the thresholds' model when asked for): the one
      given, else none."""
    if given is not None or use == "given":
        return given
    named = settings.thresholds
    if use in ("write", "need"):
        return named or THRESHOLDS_FILE
    if named is not None:
        import os

        if os.path.lexists(named):  # read, or refused by what it is
            return str(named)
        note(f"no thresholds ({named} does not exist): residuals only")
    return None


@contextmanager
def progress(items: list[Any], label: str) -> Iterator[Any]:
    """A progress bar on stderr over ``items`` on a terminal; the bare items otherwise."""
    if show_progress() and len(items) > 1:
        with click.progressbar(items, label=label, file=sys.stderr) as bar:
            yield bar
    else:
        yield items
