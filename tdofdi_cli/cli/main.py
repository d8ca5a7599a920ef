"""The ``tdofdi`` command group: error translation, verbosity, subcommand registry.

Errors become one line on stderr and an exit code here, and nowhere else; ``--traceback``
shows the Python traceback instead.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from typing import Any, NoReturn

import click

from tdofdi_cli import __version__
from tdofdi_cli.cli.common import set_verbosity, verbosity
from tdofdi_cli.errors import ExitStatus, OutputError, TdofdiError

# name -> module in tdofdi_cli.cli; each module defines a click command named ``command``.
# Imported on demand so that ``tdofdi --help`` does not load numpy, pinocchio or pandas.
COMMANDS = {
    "inspect": "inspect_cmd",
    "residuals": "residuals_cmd",
    "calibrate": "calibrate_cmd",
    "detect": "detect_cmd",
    "plot": "plot_cmd",
    "trend": "trend_cmd",
    "simulate": "simulate_cmd",
    "demo": "demo_cmd",
    "man": "man_cmd",
}


class TdofdiGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name in COMMANDS if self.get_command(ctx, name) is not None]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        module = COMMANDS.get(name)
        if module is None:
            return None
        try:
            mod = importlib.import_module(f"tdofdi_cli.cli.{module}")
        except ModuleNotFoundError as err:
            if err.name == f"tdofdi_cli.cli.{module}":
                return None  # command not built yet
            raise
        return mod.command

    def main(  # type: ignore[override]
        self,
        args: list[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        """Run the group; usage errors become one line on stderr, like every other error.
        A closed stderr (``2>&-``) takes what would go there to the null device: the
        report on stdout and the exit status are the same."""
        if sys.stderr is None:
            sys.stderr = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
        if sys.stdout is None:
            sys.stdout = _ClosedStdout()
        try:
            with _terminate_as_interrupt():
                rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.UsageError as err:
            hint = f" (see '{err.ctx.command_path} --help')" if err.ctx is not None else ""
            fail(f"{err.format_message()}{hint}")
        except click.ClickException as err:
            fail(err.format_message(), err.exit_code)
        except click.exceptions.Abort:
            click.echo("tdofdi: aborted", err=True)
            sys.exit(ExitStatus.ERROR)
        except OutputError as err:  # --help or --version into a closed stdout
            fail(str(err))
        if not standalone_mode:
            return rv
        sys.exit(rv if isinstance(rv, int) else ExitStatus.OK)

    def invoke(self, ctx: click.Context) -> Any:
        # A command starts: it reads stdin afresh. Only a loaded reader can hold a cached
        # stdin; importing it here would load numpy for every --help.
        csvlog = sys.modules.get("tdofdi_cli.logs.csvlog")
        if csvlog is not None:
            csvlog.forget_stdin()
        try:
            with warnings.catch_warnings():
                _SHOWN.clear()  # each command shows each library warning once
                warnings.simplefilter("always")
                warnings.showwarning = _show_warning
                return super().invoke(ctx)
        except TdofdiError as err:
            if ctx.meta.get("tdofdi.traceback"):
                raise
            fail(str(err))
        except KeyboardInterrupt as err:  # Ctrl-C, SIGTERM, SIGHUP: what was begun is undone
            signum = int(getattr(err, "signum", signal.SIGINT))
            if signum == signal.SIGINT:
                click.echo("tdofdi: interrupted", err=True)
            else:
                click.echo(f"tdofdi: terminated by {signal.Signals(signum).name}", err=True)
            sys.exit(128 + signum)
        except (click.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise
        except BrokenPipeError:
            # stdout closed early (``tdofdi detect ... | head``): not an error of ours.
            sys.stderr.close()
            sys.exit(ExitStatus.OK)
        except OSError as err:  # the machine's limits (no file descriptor left...), not a bug
            if ctx.meta.get("tdofdi.traceback") or verbosity(ctx) >= 2:
                raise
            from tdofdi_cli.outputs import os_error

            fail(os_error(err))
        except Exception as err:  # a bug: still one line, unless --traceback or -vv
            if ctx.meta.get("tdofdi.traceback") or verbosity(ctx) >= 2:
                raise
            fail(f"internal error: {type(err).__name__}: {err} (rerun with --traceback)")


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where the command is as Ctrl-C's KeyboardInterrupt is: the
    cleanup that runs on Ctrl-C (a temporary output beside its target, a copy of a bag or a
    URL's object in TMPDIR, the workers) runs on these as well."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


# Signals that end a command as Ctrl-C does (exit status 128 + the signal's number).
TERMINATING = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGHUP raise :class:`Terminated` while the command runs (the first one:
    later ones are ignored, so that the cleanup they start is not cut short); the handlers
    before are put back after. A signal ignored (``nohup``) or handled by the caller already
    is left as it is; so are threads other than the main one, which cannot set handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        for s in TERMINATING:
            signal.signal(s, signal.SIG_IGN)
        raise Terminated(signum)

    before = {s: signal.getsignal(s) for s in TERMINATING}
    for s, old in before.items():
        if old == signal.SIG_DFL:
            signal.signal(s, handler)
    try:
        yield
    finally:
        for s, old in before.items():
            if old is not None:
                signal.signal(s, old)


class _ClosedStdout(io.TextIOBase):
    """stdout when the command was started with it closed (``>&-``): what a command would
    write there (a report, residuals) is an OutputError, so the command fails saying so
    rather than succeed having written nothing (click writes to a missing stdout in
    silence). Commands that write files only never notice."""

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return False

    def write(self, text: Any) -> int:
        raise OutputError("cannot write to stdout: it is closed")

    @property
    def buffer(self) -> _ClosedStdout:
        return self


def fail(message: str, status: int = ExitStatus.ERROR) -> NoReturn:
    """Print one error line on stderr (printable, of bounded length, whatever the input
    held) and exit."""
    from tdofdi_cli.quote import one_line

    click.echo(f"tdofdi: error: {one_line(message)}", err=True)
    sys.exit(int(status))


_SHOWN: set[str] = set()


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Python warnings of the libraries (pandas, numpy, matplotlib) as our own one-line
    warnings, each once per command, silenced by -q; numpy's floating-point warnings are
    internal (NaN and inf are handled where they arise) and shown only with -vv."""
    from tdofdi_cli.cli.common import warn
    from tdofdi_cli.quote import one_line

    text = str(message).strip().splitlines()[0] if str(message).strip() else category.__name__
    if text in _SHOWN:
        return
    _SHOWN.add(text)
    if issubclass(category, RuntimeWarning) and verbosity() < 2:
        return
    warn(one_line(text, 300))


@click.group(
    cls=TdofdiGroup,
    invoke_without_command=True,
    context_settings={"help_option_names": ["-h", "--help"]},
)
@click.version_option(__version__, "--version", prog_name="tdofdi")
@click.option("-v", "--verbose", count=True, help="More log output on stderr (-vv: debug).")
@click.option("-q", "--quiet", is_flag=True, help="No progress or warnings on stderr.")
@click.option("--traceback", is_flag=True, help="Show the Python traceback of an error.")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool, traceback: bool) -> None:
    """Fault detection and isolation for industrial robot arms from recorded logs.

    tdofdi runs the discrete-time time-delayed observer of Caccavale, Chiacchio and Walker
    on a nominal Pinocchio model, calibrates residual thresholds from fault-free logs and
    reports, per joint, whether a sensor or an actuator fault happened, when, and how large.

    \b
    Typical use:
      tdofdi calibrate healthy/*.mcap -o thresholds.json
      tdofdi detect --thresholds thresholds.json new.mcap
    Exit codes: 0 success (detect: all healthy), 1 detect found a fault, 2 error.
    Without a command, this help (exit status 0). Manual pages: tdofdi man [COMMAND].
    """
    ctx.meta["tdofdi.traceback"] = traceback
    ctx.meta["tdofdi.quiet"] = False
    ctx.meta["tdofdi.verbose"] = 0
    set_verbosity(ctx, verbose=verbose, quiet=quiet)
    if ctx.invoked_subcommand is None:
        click.echo(ctx.get_help())
        ctx.exit(ExitStatus.OK)


def main() -> None:  # pragma: no cover
    cli()
