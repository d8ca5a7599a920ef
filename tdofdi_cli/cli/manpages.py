"""Man pages (roff) generated from the click commands: ``python -m tdofdi_cli.cli.manpages man/``.

Writes ``tdofdi.1``, ``tdofdi-<command>.1`` for every command the group lists and
``tdofdi-settings.5`` (every key of the settings file, from the settings table and the
commands' own options), and removes pages of commands that no longer exist. Each command page
has NAME, SYNOPSIS, DESCRIPTION, OPTIONS, EXIT STATUS, FILES, ENVIRONMENT, EXAMPLES and SEE
ALSO (detect also REPORT FIELDS): the help text gives the description (its "Exit status:"
paragraph goes to EXIT STATUS, its "Example" blocks to EXAMPLES), the tables below the rest.

Characters outside ASCII (µ, the hat of n̂ and M̂, ...) are written as roff strings that are
the glyph on a UTF-8 device and an ASCII fallback on the others (``groff -Tascii``: "urad",
"n^"), so that no page breaks on an ASCII terminal.

The pages carry no date, so that they only change when the help does; ``tests/test_docs.py``
fails when man/ is stale. ``pip install`` puts them in ``share/man/man1`` and ``man5`` (where
``man tdofdi`` finds them), and ``tdofdi man [PAGE]`` shows them from the installed package.
"""

from __future__ import annotations

import inspect
import sys
import unicodedata
from pathlib import Path
from typing import Any

import click

from tdofdi_cli import __version__

PROG = "tdofdi"
SETTINGS_PAGE = f"{PROG}-settings.5"

# Non-ASCII characters: roff string name, glyph on a UTF-8 device, ASCII fallback.
GLYPHS: dict[str, tuple[str, str, str]] = {
    "\u0302": ("td-hat", "\\[u0302]", "^"),  # combining circumflex: n̂ -> n^
    "µ": ("td-mu", "\\[u00B5]", "u"),
    "ω": ("td-omega", "\\[u03C9]", "w"),
    "ζ": ("td-zeta", "\\[u03B6]", "zeta"),
    "δ": ("td-delta", "\\[u03B4]", "delta"),
    "ν": ("td-nu", "\\[u03BD]", "nu"),
    "—": ("td-em", "\\[u2014]", "--"),
    "–": ("td-en", "\\[u2013]", "-"),
    "→": ("td-to", "\\[u2192]", "->"),
    "≤": ("td-le", "\\[u2264]", "<="),
    "≥": ("td-ge", "\\[u2265]", ">="),
    "±": ("td-pm", "\\[u00B1]", "+-"),
    "×": ("td-times", "\\[u00D7]", "x"),
    "·": ("td-cdot", "\\[u00B7]", "."),
    "°": ("td-deg", "\\[u00B0]", "deg"),
    "²": ("td-sq", "\\[u00B2]", "^2"),
    "’": ("td-rsquo", "\\[u2019]", "'"),
    "“": ("td-ldquo", "\\[u201C]", '"'),
    "”": ("td-rdquo", "\\[u201D]", '"'),
}


def _prologue() -> list[str]:
    """roff defining every GLYPHS string: the glyph on utf8, the fallback elsewhere."""
    utf8 = [f".ds {name} {glyph}" for name, glyph, _ in GLYPHS.values()]
    ascii_ = [f".ds {name} {fallback}" for name, _, fallback in GLYPHS.values()]
    return [
        '.\\" Non-ASCII characters: the glyph on a UTF-8 device, an ASCII fallback elsewhere.',
        ".ie '\\*[.T]'utf8' \\{\\",
        *utf8,
        ".\\}",
        ".el \\{\\",
        *ascii_,
        ".\\}",
    ]


def _char(ch: str) -> str:
    if ord(ch) < 128:
        return ch
    if ch in GLYPHS:
        return f"\\*[{GLYPHS[ch][0]}]"
    plain = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
    if plain:
        return plain
    raise ValueError(f"no roff form for {ch!r} (U+{ord(ch):04X}): add it to manpages.GLYPHS")


def escape(text: str) -> str:
    """Text for roff: backslashes and minus signs escaped, no line starting with a control
    character, characters outside ASCII as GLYPHS strings."""
    text = text.replace("\\", "\\e").replace("-", "\\-")
    text = "".join(_char(ch) for ch in text)
    return "\n".join(
        ("\\&" + line) if line.startswith((".", "'")) else line for line in text.split("\n")
    )


def _blocks(help_text: str) -> list[str]:
    return inspect.cleandoc(help_text).split("\n\n") if help_text else []


def _is_exit_status(block: str) -> bool:
    return block.lstrip().lower().startswith("exit status:")


def _is_example(block: str) -> bool:
    return block.startswith("\b") and block.split("\n", 2)[1].strip().lower().startswith("example")


def paragraphs(help_text: str) -> list[str]:
    """roff for click help text: paragraphs re-flowed, ``\\b`` blocks kept verbatim."""
    out: list[str] = []
    for block in _blocks(help_text):
        if block.startswith("\b"):
            lines = block.split("\n")[1:]
            out.append(".PP\n.nf\n" + escape("\n".join(lines)) + "\n.fi")
        else:
            out.append(".PP\n" + escape(" ".join(x.strip() for x in block.split("\n"))))
    return out


def _description(help_text: str) -> str:
    """The help without its exit-status paragraph and example blocks (they have sections)."""
    keep = [b for b in _blocks(help_text) if not (_is_exit_status(b) or _is_example(b))]
    return "\n\n".join(keep)


def _help_exit_status(help_text: str) -> str | None:
    for block in _blocks(help_text):
        if _is_exit_status(block):
            return " ".join(x.strip() for x in block.split("\n")).split(":", 1)[1].strip()
    return None


def _help_examples(help_text: str) -> list[tuple[str, str]]:
    out = []
    for block in _blocks(help_text):
        if _is_example(block):
            lines = block.split("\n")[1:]
            title = lines[0].strip().rstrip(":")
            title = title[len("Example") :].strip(" ():") or "Example"
            out.append((title[0].upper() + title[1:], "\n".join(x.strip() for x in lines[1:])))
    return out


# -- what the help text does not say: exit status, files, environment, examples ---------------
DEFAULT_EXIT = "0 on success, 2 on an error (bad usage, an unreadable input, an output that "
DEFAULT_EXIT += "cannot be written); the error is one line on stderr."
EXIT_DETAIL = 'An error is one line on stderr starting with "tdofdi: error:".'

FILES_ALL = [
    (
        "tdofdi.toml",
        "Settings file: the first found in the working directory or its parents, unless "
        "--config names one (tdofdi -v says which). See tdofdi-settings(5).",
    ),
]
FILES_BY_COMMAND: dict[str, list[tuple[str, str]]] = {
    "calibrate": [
        (
            "thresholds.json",
            "Written unless -o or the settings file's thresholds say "
            "otherwise; an existing file is kept unless --force.",
        ),
    ],
    "detect": [
        (
            "thresholds.json",
            "Read unless --thresholds or the settings file's thresholds say otherwise.",
        ),
    ],
    "plot": [("thresholds.json", "Bounds drawn from --thresholds FILE when given.")],
    "trend": [
        (
            "HISTORY",
            "The SQLite database detect --history writes (schema in TREND FIELDS); read only.",
        ),
    ],
}
ENVIRONMENT = [
    ("TMPDIR", "Where tdofdi demo makes its folder when --out is not given."),
    ("MPLCONFIGDIR", "matplotlib's configuration and cache folder (figures)."),
    (
        "MANPATH",
        "Where man looks for pages; pip install puts tdofdi's in the environment's "
        "share/man, which man finds from PATH.",
    ),
]
EXAMPLES: dict[str, list[tuple[str, str]]] = {
    "": [
        (
            "Calibrate on fault-free runs, then check a new one",
            "tdofdi calibrate healthy/*.mcap -o thresholds.json\n"
            "tdofdi detect --thresholds thresholds.json today.mcap",
        ),
        ("The whole job on built-in data", "tdofdi demo"),
    ],
    "inspect": [
        ("What a bag holds, for people", "tdofdi inspect run.mcap"),
        (
            "The same as JSON, and a thresholds file",
            "tdofdi inspect run.mcap --format json\ntdofdi inspect thresholds.json",
        ),
    ],
    "residuals": [("Residuals of one log as CSV", "tdofdi residuals run.mcap -o run.csv")],
    "calibrate": [
        (
            "Thresholds from four fault-free runs",
            "tdofdi calibrate healthy/*.mcap -o thresholds.json",
        ),
        ("Wider bounds on a UR5e", "tdofdi calibrate --robot ur5e --margin 1.0 runs/*.csv --force"),
    ],
    "detect": [
        ("A report for people", "tdofdi detect --thresholds thresholds.json today.mcap"),
        (
            "The logs that are not healthy, from a pipe",
            "tdofdi -q detect --format jsonl logs/*.mcap \\\n"
            "    | jq -r 'select(.status != \"healthy\") | .log'",
        ),
        (
            "Figures and residuals per log",
            "tdofdi detect logs/*.mcap --plot 'figures/{stem}.png' --residuals-out '{stem}.mcap'",
        ),
    ],
    "plot": [
        ("The figure of one log", "tdofdi plot run.mcap --thresholds thresholds.json -o run.png")
    ],
    "trend": [
        (
            "A nightly sweep that keeps a history, then asks which joint wears",
            "tdofdi -q detect --history fleet.db --cell cell-7 logs/cell-7/*.mcap\n"
            "tdofdi trend fleet.db --cell cell-7 --plot cell-7.png",
        ),
        (
            "The rising figures as JSON lines",
            "tdofdi trend fleet.db --format jsonl | jq 'select(.trending)'",
        ),
    ],
    "simulate": [
        ("An actuator that fails", "tdofdi simulate -o null.mcap --fault actuator:5:null@2.0"),
    ],
    "demo": [("Keep the demo's folder", "tdofdi demo --out demo")],
    "man": [("This page, and the settings keys", "tdofdi man man\ntdofdi man settings")],
}

# detect's report: one object per log (JSON lines, or a JSON array), INTERFACE.md.
REPORT_FIELDS: list[tuple[str, str]] = [
    ("log", "The path as given."),
    ("status", "healthy, fault or error."),
    (
        "sample_time, samples, start_time, duration",
        "Sample time (s), samples read, log time "
        "of the first sample (s; seconds since the epoch when the log's time is absolute), "
        "length (s).",
    ),
    ("faults[]", "Primary faults, earliest first, with the fields below."),
    (
        "alarms[]",
        "Threshold crossings on other joints, consequences of a fault above "
        "(caused_by names its joint); the same fields.",
    ),
    ("joint, type", "The joint, and sensor or actuator."),
    ("mode", "sensor: bias, drift, freeze; actuator: offset, scale, null, ramp (when known)."),
    (
        "onset_time, onset_offset",
        "Log time of the first threshold crossing, and the same in seconds after the first sample.",
    ),
    ("onset_iso, end_iso", "The same as ISO 8601 UTC dates, when the log's time is absolute."),
    ("end_time, end_offset", "When the fault ends within the log."),
    (
        "from_start",
        "True for an actuator fault already there at the log's first residuals (or a gap's "
        "end): its size is its level against the model, with no healthy stretch before it.",
    ),
    ("size, unit", "Estimated size: rad for a sensor fault, N m for an actuator fault."),
    ("rate, ratio", "A drift's rate (rad/s); a scale fault's delivered over commanded torque."),
    ("rise_time", "A ramp's rise time (s): how long the torque error took to reach its size."),
    (
        "components",
        "The components that crossed: r_pos.<joint>, r_tau.<joint>, and the torque channels "
        "f_tau.<joint>, s_tau.<joint>, h_tau.<joint> (the slow channel on a joint held still).",
    ),
    (
        "joints[]",
        "Every joint: joint, status (ok, fault or alarm), peak_over_threshold (the largest "
        "|statistic| over its bound), peaks (the same per monitored channel: r_pos, r_tau, ...).",
    ),
    ("warnings[]", "What was found in the log and how it was handled."),
    (
        "unobservable[]",
        "Only when there is one: a joint whose reading cannot show a fault, as joint, "
        "reading (position: it never changes over the whole log, a joint held still or a "
        "frozen reading; torque: the commanded torque is zero throughout) and why; each "
        "also a warning.",
    ),
    ("error", "Why the log could not be checked (status error only)."),
    (
        "condition",
        "With --history: the log's content digest (SHA-256 of its time, position and torque "
        "values), model, observer and per joint: error_rms, error_p95, error_p99 (the torque "
        "prediction error over the joint's motion, N m), friction_coulomb, friction_viscous "
        "(identified on this log where the joint moved both ways), travel (rad), "
        "moving_seconds (s); null where the log cannot give one.",
    ),
]

# trend's output: one object per cell, thresholds, joint and figure.
TREND_FIELDS: list[tuple[str, str]] = [
    ("cell, joint", "The cell (setting cell) and the joint."),
    (
        "figure, unit",
        "friction_coulomb (N m), friction_viscous (N m s/rad), error_rms, error_p99 (N m), "
        "peak_over_bound (the largest |statistic| over its bound).",
    ),
    ("thresholds", "The first 16 hex digits of the thresholds' digest: a series per file."),
    ("logs, first, last", "How many logs have the figure, the first and last (ISO 8601 UTC)."),
    ("value, baseline", "The latest value; the median of the first --trend-days days."),
    (
        "slope_per_day, slope_stderr",
        "Theil-Sen slope over the last --trend-days days, per day, and its standard error.",
    ),
    (
        "trending",
        "true when the slope is over 3 standard errors and the fitted line's latest value is "
        "over the baseline by 4 robust spreads and by 5 % of it.",
    ),
    ("limit", "The baseline times --trend-limit (peak_over_bound: 1); null for a baseline <= 0."),
    ("reaches_limit", "When the fitted line reaches the limit (ISO 8601), trending only."),
]

HISTORY_SCHEMA = (
    "Table logs: id, digest, thresholds (SHA-256 of the thresholds file's content), cell, "
    "path, time (the first sample's, s since the epoch; when the log's time is not absolute, "
    "when it was recorded, time_source says which), start_time, duration, samples, status, "
    "model, observer, recorded; one row per digest, thresholds and cell (the same log again "
    "replaces it). Table joints: log (logs.id), joint, status, peak_over_bound, peaks (JSON "
    "per channel), error_rms, error_p95, error_p99, friction_coulomb, friction_viscous, "
    "travel, moving_seconds. Table meta: schema_version (1). WAL mode; one transaction per "
    "log, written before its report is printed."
)


def _tp(term: str, text: str) -> str:
    return f".TP\n\\fB{escape(term)}\\fR\n{escape(text)}"


def _options(command: click.Command, ctx: click.Context) -> list[str]:
    out = []
    for param in command.get_params(ctx):
        if not isinstance(param, click.Option):
            continue  # arguments are in the synopsis and the description
        record = param.get_help_record(ctx)
        if record is None:
            continue
        opts, help_text = record
        out.append(_tp(opts, help_text))
    return out


def _header(name: str, summary: str, section: str = "1") -> list[str]:
    title = name.upper()
    return [
        f'.TH "{escape(title)}" "{section}" "" "{PROG} {__version__}" "{PROG} manual"',
        *_prologue(),
        ".SH NAME",
        f"{escape(name)} \\- {escape(summary)}",
    ]


def _examples(items: list[tuple[str, str]]) -> list[str]:
    out = [".SH EXAMPLES"]
    for title, text in items:
        out.append(f".PP\n{escape(title)}:\n.PP\n.RS 4\n.nf\n{escape(text)}\n.fi\n.RE")
    return out


def _common_sections(
    name: str, exit_status: str | None, examples: list[tuple[str, str]]
) -> list[str]:
    lines = [".SH EXIT STATUS", f".PP\n{escape(exit_status or DEFAULT_EXIT)}"]
    if exit_status:
        lines.append(f".PP\n{escape(EXIT_DETAIL)}")
    lines.append(".SH FILES")
    for path, text in FILES_ALL + FILES_BY_COMMAND.get(name, []):
        lines.append(_tp(path, text))
    lines.append(".SH ENVIRONMENT")
    lines.append(f".PP\n{escape('tdofdi reads no environment variable of its own. It honours:')}")
    for var, text in ENVIRONMENT:
        lines.append(_tp(var, text))
    if examples:
        lines += _examples(examples)
    return lines


def _context(group: click.Group) -> click.Context:
    """The group's context as the shell would make it (its help option names, -h too)."""
    return click.Context(group, info_name=PROG, **group.context_settings)


def command_page(group: click.Group, name: str) -> str:
    """The man page of ``tdofdi <name>``."""
    root = _context(group)
    command = group.get_command(root, name)
    assert command is not None
    ctx = click.Context(command, info_name=name, parent=root)
    help_text = command.help or ""
    usage = " ".join(command.collect_usage_pieces(ctx))
    lines = _header(f"{PROG}-{name}", command.get_short_help_str(limit=200).rstrip("."))
    lines += [".SH SYNOPSIS", f"\\fB{PROG} {escape(name)}\\fR {escape(usage)}"]
    lines += [".SH DESCRIPTION", *paragraphs(_description(help_text))]
    options = _options(command, ctx)
    if options:
        lines += [".SH OPTIONS", *options]
    if name == "detect":
        lines.append(".SH REPORT FIELDS")
        lines.append(
            ".PP\n"
            + escape(
                "--format jsonl writes one JSON object per log and line, --format json the same "
                "objects as one array, --format csv one row per fault and alarm. The fields:"
            )
        )
        lines += [_tp(field, text) for field, text in REPORT_FIELDS]
    if name == "trend":
        lines.append(".SH TREND FIELDS")
        lines.append(
            ".PP\n"
            + escape(
                "--format jsonl writes one JSON object per cell, joint and figure and line, "
                "json the same objects as one array, csv one row each. The fields:"
            )
        )
        lines += [_tp(field, text) for field, text in TREND_FIELDS]
    if name in ("detect", "trend"):
        lines += [".SH HISTORY", ".PP\n" + escape(HISTORY_SCHEMA)]
    examples = _help_examples(help_text) + EXAMPLES.get(name, [])
    lines += _common_sections(name, _help_exit_status(help_text), examples)
    lines += [".SH SEE ALSO", f"\\fB{PROG}\\fR(1), \\fB{PROG}\\-settings\\fR(5)"]
    return "\n".join(lines) + "\n"


def group_page(group: click.Group) -> str:
    """The man page of ``tdofdi`` itself: global options and the list of commands."""
    ctx = _context(group)
    names = group.list_commands(ctx)
    help_text = group.help or ""
    lines = _header(PROG, group.get_short_help_str(limit=200).rstrip("."))
    lines += [".SH SYNOPSIS", f"\\fB{PROG}\\fR [OPTIONS] COMMAND [ARGS]..."]
    lines += [".SH DESCRIPTION", *paragraphs(help_text)]
    lines += [".SH OPTIONS", *_options(group, ctx)]
    lines.append(".SH COMMANDS")
    for name in names:
        command = group.get_command(ctx, name)
        assert command is not None
        lines.append(
            f".TP\n\\fB{PROG}\\-{escape(name)}\\fR(1)\n"
            + escape(command.get_short_help_str(limit=200))
        )
    exit_status = (
        "0 success (detect: every log healthy), 1 detect found a fault, 2 an error. "
        "Run without a command, tdofdi prints its usage and exits 0."
    )
    lines += _common_sections("", exit_status, EXAMPLES[""])
    lines.append(".SH SEE ALSO")
    see = [f"\\fB{PROG}\\-{escape(n)}\\fR(1)" for n in names] + [f"\\fB{PROG}\\-settings\\fR(5)"]
    lines.append(", ".join(see))
    return "\n".join(lines) + "\n"


def _default(value: Any) -> str:
    if value is None or value == ():
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return "[" + ", ".join(f"{v:g}" if isinstance(v, float) else repr(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:g}" if isinstance(value, float) else str(value)


def _scope_commands(group: click.Group, ctx: click.Context) -> dict[str, list[str]]:
    """Setting name -> the commands that take it as an option."""
    from tdofdi_cli import settings as table
    from tdofdi_cli.cli.options import TableOption

    out: dict[str, list[str]] = {name: [] for name in table.specs()}
    for cmd_name in group.list_commands(ctx):
        command = group.get_command(ctx, cmd_name)
        assert command is not None
        for param in command.params:
            if isinstance(param, TableOption) and param.name in out:
                out[param.name].append(cmd_name)
    return out


def settings_page(group: click.Group) -> str:
    """``tdofdi-settings(5)``: every key of the settings file, from the settings table and the
    commands' own options."""
    from tdofdi_cli import settings as table

    ctx = _context(group)
    takes = _scope_commands(group, ctx)
    lines = _header(f"{PROG}-settings", "the tdofdi.toml settings file", section="5")
    lines += [".SH SYNOPSIS", "\\fBtdofdi.toml\\fR, or \\fB\\-\\-config\\fR \\fIFILE\\fR"]
    intro = [
        "A TOML file that holds what would otherwise be repeated on every command line: the "
        "model, the joints, topics, observer options, calibration settings, the thresholds "
        "file and the calibration logs, and any command's own options in a table named after "
        "the command.",
        "A command uses the file given by --config FILE, else the first tdofdi.toml it finds "
        "in the working directory or one of its parents, up to the filesystem root (as git "
        "and ruff find theirs); tdofdi -v names the file it uses. Options typed on the command "
        "line win over the file, the file over the defaults. Relative paths in the file are "
        "relative to the file's folder.",
        "An unknown key or table, a value of the wrong type or out of range stops the command "
        "with one line on stderr naming the key and the file (exit status 2).",
    ]
    lines += [".SH DESCRIPTION", *(f".PP\n{escape(p)}" for p in intro)]
    lines.append(".SH KEYS")
    lines.append(
        ".PP\n"
        + escape(
            "At the top of the file. Each key is the option of the same name with _ for - "
            "(--position-topic: position_topic)."
        )
    )
    for name, spec in table.specs().items():
        where = ", ".join(takes.get(name, []))
        kind = spec.what or (f"one of {', '.join(spec.choices)}" if spec.choices else "a string")
        term = f"{name} = {kind}"
        text = spec.help
        if "Default:" not in text:
            text += f" Default: {_default(table.default(name))}."
        text += f" Used by: {where}." if where else " In the settings file only."
        lines.append(_tp(term, text))
    lines.append(".SH COMMAND TABLES")
    lines.append(
        ".PP\n"
        + escape(
            "A table named after a command holds that command's own options, by their long "
            "name with _ for -; lists are written as TOML lists (q0 = [0.1, 0.2]), repeatable "
            'options as a list of strings (fault = ["sensor:5:bias=0.002@2.7"]). Shared '
            "settings go at the top, not in a table. --config, --force, -v, -q, --help and "
            "the options a command requires are for the command line only."
        )
    )
    lines += _command_tables(group, ctx)
    example = (
        'robot = "ur5e"\n'
        'joints = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",\n'
        '          "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]\n'
        'position_topic = "/joint_states"\n'
        'inertia = "full"\n'
        "margin = 0.5\n"
        'calibration_logs = ["healthy/*.mcap"]\n'
        'thresholds = "thresholds.json"\n'
        "\n"
        "[detect]\n"
        'format = "jsonl"\n'
        "\n"
        "[simulate]\n"
        "payload_mass = 2.0"
    )
    lines += [".SH EXAMPLES", ".PP\n.RS 4\n.nf\n" + escape(example) + "\n.fi\n.RE"]
    lines += [".SH FILES", _tp("tdofdi.toml", "In the working directory or a parent.")]
    lines += [".SH SEE ALSO", f"\\fB{PROG}\\fR(1)"]
    return "\n".join(lines) + "\n"


def _command_tables(group: click.Group, ctx: click.Context) -> list[str]:
    """The settings page's ``[command]`` tables: each command's own options that the
    settings file may hold, by their file key."""
    from tdofdi_cli.cli.options import file_key, section_options

    lines = []
    for cmd_name in group.list_commands(ctx):
        command = group.get_command(ctx, cmd_name)
        assert command is not None
        options = section_options(command)
        if not options or "config" not in {p.name for p in command.params}:
            continue
        lines.append(f".SS [{escape(cmd_name)}]")
        cmd_ctx = click.Context(command, info_name=cmd_name, parent=ctx)
        for key, param in options.items():
            record = param.get_help_record(cmd_ctx)
            text = record[1] if record else ""
            lines.append(_tp(f"{file_key(param)}  ({record[0] if record else key})", text))
    return lines


def pages(group: click.Group | None = None) -> dict[str, str]:
    """File name -> page text, for the group, each of its commands and the settings file."""
    if group is None:
        from tdofdi_cli.cli.main import cli

        group = cli
    ctx = _context(group)
    out = {f"{PROG}.1": group_page(group)}
    for name in group.list_commands(ctx):
        out[f"{PROG}-{name}.1"] = command_page(group, name)
    out[SETTINGS_PAGE] = settings_page(group)
    return out


def write_pages(folder: str | Path) -> list[str]:
    """Write every page into ``folder`` (created) and remove stale tdofdi pages there."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    generated = pages()
    for pattern in (f"{PROG}*.1", f"{PROG}*.5"):
        for stale in folder.glob(pattern):
            if stale.name not in generated:
                stale.unlink()
    for name, text in generated.items():
        (folder / name).write_text(text, encoding="utf-8")
    return sorted(generated)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or args[0].startswith("-"):
        print("usage: python -m tdofdi_cli.cli.manpages FOLDER", file=sys.stderr)
        return 2
    for name in write_pages(args[0]):
        print(Path(args[0]) / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
