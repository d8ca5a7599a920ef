"""Generated docs are checked: man/ is current, every command and option has help, and the
README's commands are the ones CI runs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import click
import pytest

from tdofdi_cli.cli.main import COMMANDS, cli
from tdofdi_cli.cli.manpages import escape, pages, paragraphs, write_pages

from .helpers import run

ROOT = Path(__file__).resolve().parents[1]


def commands():
    ctx = click.Context(cli, info_name="tdofdi")
    return [(name, cli.get_command(ctx, name)) for name in cli.list_commands(ctx)]


def test_man_pages_are_current(tmp_path):
    written = write_pages(tmp_path)
    stale = [
        name
        for name in written
        if not (ROOT / "man" / name).is_file()
        or (ROOT / "man" / name).read_text(encoding="utf-8")
        != (tmp_path / name).read_text(encoding="utf-8")
    ]
    extra = sorted(
        p.name
        for pattern in ("tdofdi*.1", "tdofdi*.5")
        for p in (ROOT / "man").glob(pattern)
        if p.name not in written
    )
    assert not stale and not extra, (
        f"man/ is stale ({', '.join(stale + extra)}): run python -m tdofdi_cli.cli.manpages man/"
    )


def test_a_page_for_every_registered_command():
    names = {name for name, _ in commands()}
    assert set(pages()) == {"tdofdi.1", "tdofdi-settings.5"} | {f"tdofdi-{n}.1" for n in names}
    assert names <= set(COMMANDS)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_and_option_has_help(name):
    command = dict(commands()).get(name)
    if command is None:
        pytest.skip(f"{name} is not built yet")
    assert command.help and command.help.strip(), f"tdofdi {name} has no help text"
    for param in command.params:
        if isinstance(param, click.Option):
            assert param.help and param.help.strip(), f"tdofdi {name} {param.opts[0]}: no help"


def test_group_options_have_help():
    assert cli.help
    for param in cli.params:
        assert isinstance(param, click.Option) and param.help, param.name


def test_roff_escaping():
    assert escape("--k1 a\\b") == "\\-\\-k1 a\\eb"
    assert escape(".starts with a dot") == "\\&.starts with a dot"
    assert paragraphs("One\nline.\n\n\b\n  kept\n  as is") == [
        ".PP\nOne line.",
        ".PP\n.nf\n  kept\n  as is\n.fi",
    ]


def test_readme_starts_with_the_two_setup_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("```sh\n", 1)[1].split("```", 1)[0].splitlines()
    assert block[:2] == [
        "pip install -e . && tdofdi demo",
        "pip install -e '.[test]' && python -m pytest -q",
    ]
    assert (
        "pip install -q -e '.[test]' && python -m pytest -q" in (ROOT / ".ci" / "run").read_text()
    )


def test_help_of_every_command_loads_no_heavy_module():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from click.testing import CliRunner\n"
        "from tdofdi_cli.cli.main import cli\n"
        "for name in [None] + cli.list_commands(None):\n"
        "    args = ['--help'] if name is None else [name, '--help']\n"
        "    assert CliRunner().invoke(cli, args).exit_code == 0, name\n"
        "heavy = {'numpy', 'pandas', 'pinocchio', 'matplotlib', 'mcap', 'rosbags'}\n"
        "print(sorted(heavy & set(sys.modules)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout


SECTIONS = ["NAME", "SYNOPSIS", "DESCRIPTION", "OPTIONS", "EXIT STATUS", "FILES", "ENVIRONMENT"]


@pytest.mark.parametrize("name", list(COMMANDS))
def test_command_pages_have_the_usual_sections(name):
    page = pages()[f"tdofdi-{name}.1"]
    heads = [line[4:].strip('"') for line in page.splitlines() if line.startswith(".SH ")]
    expected = SECTIONS + (["REPORT FIELDS"] if name == "detect" else []) + ["EXAMPLES"]
    assert [h for h in heads if h in expected] == sorted(expected, key=heads.index)
    assert "tdofdi\\-settings\\fR(5)" in page


def test_detect_page_lists_the_report_fields():
    page = pages()["tdofdi-detect.1"]
    fields = page.split(".SH REPORT FIELDS", 1)[1].split(".SH ", 1)[0]
    for field in ("status", "onset_offset", "onset_iso", "mode", "caused_by", "warnings"):
        assert field in fields


def test_exit_status_comes_from_the_help_not_the_description():
    page = pages()["tdofdi-detect.1"]
    description = page.split(".SH DESCRIPTION", 1)[1].split(".SH OPTIONS", 1)[0]
    exit_status = page.split(".SH EXIT STATUS", 1)[1].split(".SH ", 1)[0]
    assert "Exit status" not in description and "1 a fault in at least one log" in exit_status


def test_settings_page_lists_every_key_and_command_table():
    from tdofdi_cli import settings as table
    from tdofdi_cli.cli.main import cli
    from tdofdi_cli.cli.options import section_options

    page = pages()["tdofdi-settings.5"]
    assert page.startswith('.TH "TDOFDI\\-SETTINGS" "5"')
    for name, spec in table.specs().items():
        assert f".TP\n\\fB{escape(name)} = " in page, name
        assert escape(spec.help.split(".")[0]) in page, name
    assert "Default: 2." in page  # margin's default, from the table
    for name, command in commands():
        options = section_options(command)
        if options and "config" in {p.name for p in command.params}:
            assert f".SS [{name}]" in page
            for key in options:
                assert f"\\fB{escape(key)}  (" in page, (name, key)
    assert cli is not None


groff = pytest.mark.skipif(shutil.which("groff") is None, reason="groff not installed")


@groff
@pytest.mark.parametrize("name", sorted(pages()))
def test_pages_render_in_ascii_without_warnings(name, tmp_path):
    path = tmp_path / name
    path.write_text(pages()[name], encoding="utf-8")
    out = subprocess.run(
        ["groff", "-Tascii", "-man", "-ww", "-P-cbou", str(path)], capture_output=True
    )
    assert out.returncode == 0 and out.stderr == b"", out.stderr.decode()
    text = out.stdout.decode("ascii")  # raises on any byte that is not ASCII
    assert "NAME" in text and "SYNOPSIS" in text


@groff
def test_hats_and_micro_have_ascii_fallbacks_and_utf8_glyphs(tmp_path):
    path = tmp_path / "tdofdi-detect.1"
    path.write_text(pages()["tdofdi-detect.1"], encoding="utf-8")
    ascii_ = subprocess.run(["groff", "-Tascii", "-man", "-P-cbou", str(path)], capture_output=True)
    utf8 = subprocess.run(["groff", "-Tutf8", "-man", "-P-cbou", str(path)], capture_output=True)
    assert "Terms of n^ in h_d" in " ".join(ascii_.stdout.decode("ascii").split())
    assert "Terms of n\u0302 in h_d" in " ".join(utf8.stdout.decode("utf-8").split())
    assert escape("5 µrad") == "5 \\*[td-mu]rad"
    with pytest.raises(ValueError, match="GLYPHS"):
        escape("\u2603")  # a snowman has no form: the generator says where to add one


def test_tdofdi_man_shows_the_installed_pages():
    for page, name in (
        (None, "tdofdi.1"),
        ("detect", "tdofdi-detect.1"),
        ("settings", "tdofdi-settings.5"),
    ):
        result = run("man", *([page] if page else []), "--roff", catch_exceptions=True)
        assert result.exit_code == 0 and result.stdout == pages()[name]
    result = run("man", "detcet", catch_exceptions=True)
    assert result.exit_code == 2 and "detect" in result.stderr and "settings" in result.stderr


def test_bare_tdofdi_prints_the_help_and_exits_0():
    result = subprocess.run(
        [sys.executable, "-m", "tdofdi_cli"], capture_output=True, text=True, cwd=ROOT
    )
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout.startswith("Usage: ") and "Commands:" in result.stdout


@pytest.mark.slow
def test_a_wheel_installs_the_man_pages_where_man_finds_them(tmp_path):
    # pip install . (not editable) builds this wheel: its data go to <env>/share/man, which
    # man-db finds from <env>/bin on PATH.
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(ROOT)],
        check=True,
    )
    import zipfile

    (wheel,) = tmp_path.glob("*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    data = "tdofdi-0.1.0.data/data/share/man/"
    assert f"{data}man1/tdofdi.1" in names and f"{data}man5/tdofdi-settings.5" in names
    assert {f"{data}man1/{p}" for p in pages() if p.endswith(".1")} <= set(names)
