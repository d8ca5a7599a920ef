"""The options the commands share, generated from the settings table (``tdofdi_cli.settings``).

Each setting's option has its name, choices, metavar, help and check from the table; its
default is ``None`` here, so that :func:`pop_settings` can tell what the user typed from what
the settings file or the table's default provides. The help says the table's default.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from tdofdi_cli import settings as table

F = TypeVar("F", bound=Callable[..., Any])


def _callback(name: str) -> Callable[[click.Context, click.Parameter, Any], Any]:
    spec = table.specs()[name]

    def check(ctx: click.Context, param: click.Parameter, value: Any) -> Any:
        if value is None:
            return None
        try:
            return spec.coerce(value)
        except ValueError as err:
            raise click.BadParameter(str(err)) from None

    return check


def _default_text(name: str) -> str:
    value = table.default(name)
    if value is None or value == ():
        return ""
    if isinstance(value, bool):
        return " Default: on." if value else " Default: off."
    if isinstance(value, tuple):
        value = ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
    return f" Default: {value}."


class TableOption(click.Option):
    """An option generated from the settings table (a shared setting)."""


def setting_option(name: str) -> Callable[[F], F]:
    """The click option of setting ``name``."""
    spec = table.specs()[name]
    helptext = spec.help
    if "Default:" not in helptext:
        helptext += _default_text(name)
    if spec.flag is not None:
        return click.option(
            spec.flag, name, default=None, envvar=spec.env, help=helptext, cls=TableOption
        )
    return click.option(
        table.option_name(name),
        name,
        cls=TableOption,
        type=click.Choice(spec.choices) if spec.choices else str,
        default=None,
        envvar=spec.env,
        metavar=spec.metavar,
        callback=_callback(name),
        help=helptext,
    )


config_option = click.option(
    "--config",
    type=click.Path(dir_okay=False),
    default=None,
    help="Settings file (TOML). Default: tdofdi.toml in the working directory or its nearest "
    "parent that has one (tdofdi -v says which).",
)


def scope_options(*scopes: str, only: tuple[str, ...] = ()) -> Callable[[F], F]:
    """The options of every setting in ``scopes`` (and those named in ``only``), in table
    order."""
    names = [n for n, s in table.specs().items() if s.scope in scopes or n in only]

    def decorator(f: F) -> F:
        for name in reversed(names):
            f = setting_option(name)(f)
        return f

    return decorator


def model_options(f: F) -> F:
    """--config and the model's settings."""
    return config_option(scope_options(table.MODEL)(f))


def all_observer_options(f: F) -> F:
    """Model, observer and log settings: what every command that runs the observer takes."""
    return config_option(scope_options(table.MODEL, table.OBSERVER, table.LOG)(f))


calibrate_options = scope_options(table.CALIBRATE)
cluster_options = scope_options(table.CLUSTER)
history_options = scope_options(table.HISTORY)


def pop_settings(kwargs: dict[str, Any], **extra: Any) -> table.Settings:
    """Remove the settings' options from a command's kwargs and resolve them into Settings
    (the command line over the settings file over the table's defaults)."""
    given = {k: kwargs.pop(k) for k in list(kwargs) if k in table.specs()}
    given.update(extra)
    return table.resolve_settings(given, kwargs.pop("config", None))


def _report_format(ctx: click.Context, param: click.Parameter, value: str | None) -> str:
    """Default: the table for people on a terminal, JSON lines in a pipe."""
    import sys

    return value or ("table" if sys.stdout.isatty() else "jsonl")


# The report formats of detect and demo (tdofdi_cli.report renders them).
report_format_option = click.option(
    "--format",
    "fmt",
    type=click.Choice(["table", "json", "jsonl", "csv"]),
    default=None,
    callback=_report_format,
    help="Report format: table (for people; one row per joint), json (one array), jsonl (one "
    "object per log and line), csv (one row per fault and alarm). Default: table on a "
    "terminal, jsonl otherwise.",
)


def verbosity_options(f: F) -> F:
    """-v/-q on a subcommand, as on the group (``tdofdi detect -q LOG`` as ``tdofdi -q ...``)."""
    from tdofdi_cli.cli.common import set_verbosity

    def verbose(ctx: click.Context, param: click.Parameter, value: int) -> int:
        if value:
            set_verbosity(ctx, verbose=value)
        return value

    def quiet(ctx: click.Context, param: click.Parameter, value: bool) -> bool:
        if value:
            set_verbosity(ctx, quiet=True)
        return value

    f = click.option(
        "-v",
        "--verbose",
        count=True,
        expose_value=False,
        callback=verbose,
        help="More log output on stderr (-vv: debug).",
    )(f)
    return click.option(
        "-q",
        "--quiet",
        is_flag=True,
        expose_value=False,
        callback=quiet,
        help="No progress or warnings on stderr.",
    )(f)


# -- a command's own options from its table in the settings file ------------------------------
# Options no settings file may set: where the file is, the safety switch, verbosity, help.
_NOT_IN_FILE = frozenset({"config", "force", "help", "verbose", "quiet"})


def file_key(param: click.Parameter) -> str | None:
    """The settings-file key of a command's option: its long name with ``_`` for ``-``."""
    longs = [o for o in param.opts if o.startswith("--")]
    return longs[0][2:].replace("-", "_") if longs else None


def section_options(command: click.Command) -> dict[str, click.Option]:
    """The options a command's ``[NAME]`` table in the settings file may set, by key: every
    option of its own (not a shared setting, which goes at the top level; not a required
    one), except --config, --force, -v/-q and --help."""
    out: dict[str, click.Option] = {}
    for param in command.params:
        key = file_key(param)
        if not isinstance(param, click.Option) or key is None or not param.expose_value:
            continue
        if key in _NOT_IN_FILE or isinstance(param, TableOption) or param.required:
            continue  # (a required option is parsed before the file is read)
        if key in table.specs() and table.specs()[key].scope == table.FILE:
            continue  # thresholds: the top-level key
        out[key] = param
    return out


def _file_value(param: click.Option, value: Any) -> Any:
    """A TOML value in the form the option's parser takes: a list becomes a comma list (or
    the repeated values of a repeatable option); a text option (a path, a fault
    specification) takes strings, not numbers or booleans."""
    text = isinstance(param.type, (click.types.StringParamType, click.Path))
    if param.multiple:
        items = value if isinstance(value, list) else [value]
        if text and not all(isinstance(v, str) for v in items):
            raise ValueError(f"must be a string or a list of strings, not {value!r}")
        return items
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    if text and not isinstance(value, str):
        raise ValueError(f"must be a string, not {value!r}")
    return value


def apply_file_section(ctx: click.Context) -> None:
    """Give the command's options not typed on the command line the values of its table in
    the settings file (``[detect] format = "jsonl"``); BadSettings naming the key."""
    from pathlib import Path

    from tdofdi_cli.cli.main import COMMANDS
    from tdofdi_cli.errors import BadSettings
    from tdofdi_cli.files import check_file

    if "config" not in ctx.params:
        return
    config = ctx.params["config"]
    path = Path(config) if config is not None else table.find_config()
    if path is None:
        return
    check_file(path, "settings file", BadSettings)  # a FIFO, a device: refused by what it is
    sections = table.file_sections(path)
    unknown = sorted(set(sections) - set(COMMANDS))
    if unknown:
        raise BadSettings(
            f"unknown table [{unknown[0]}] in {path}; tables are named after commands: "
            f"{', '.join(COMMANDS)}"
        )
    name = ctx.info_name or ""
    assert ctx.command is not None
    allowed = section_options(ctx.command)
    for key, value in sections.get(name, {}).items():
        param = allowed.get(key)
        if param is None:
            where = f"settings key {key!r} in [{name}] of {path}"
            if key in table.specs() and (
                table.specs()[key].scope == table.FILE
                or any(isinstance(p, TableOption) and p.name == key for p in ctx.command.params)
            ):
                raise BadSettings(f"{where}: a shared setting; put it at the top of the file")
            if key in _NOT_IN_FILE:
                raise BadSettings(f"{where}: --{key} is for the command line only")
            raise BadSettings(
                f"{where} is not an option of tdofdi {name}; keys: {', '.join(allowed)}"
            )
        assert param.name is not None
        source = ctx.get_parameter_source(param.name)
        if source not in (click.core.ParameterSource.DEFAULT, None):
            continue  # typed on the command line: that wins
        try:
            ctx.params[param.name] = param.process_value(ctx, _file_value(param, value))
        except ValueError as err:
            raise BadSettings(f"settings key {key!r} in [{name}] of {path} {err}") from None
        except click.UsageError as err:
            raise BadSettings(
                f"settings key {key!r} in [{name}] of {path}: {err.format_message()}"
            ) from None


class SettingsCommand(click.Command):
    """A command whose own options can also come from its table in the settings file."""

    def invoke(self, ctx: click.Context) -> Any:
        apply_file_section(ctx)
        return super().invoke(ctx)
