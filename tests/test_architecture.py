"""The package's structure: one default per setting, one pipeline, no import cycles, the
command line and the library agreeing."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest

from tdofdi_cli import settings as table

from .helpers import run

PACKAGE = Path(__file__).resolve().parents[1] / "tdofdi_cli"


def test_command_line_and_library_calibrate_write_the_same_bounds(logs, tmp_path):
    """``tdofdi calibrate`` with its defaults and ``Analysis(Settings()).calibrate`` give the
    same bounds for the same logs: the command line has no defaults of its own."""
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.settings import Settings

    healthy = [logs[f"healthy{i}"] for i in range(3)]
    out = tmp_path / "cli.json"
    result = run("-q", "calibrate", *healthy, "-o", str(out), catch_exceptions=True)
    assert result.exit_code == 0, result.stderr
    data = json.loads(out.read_text())
    th = Analysis(Settings()).calibrate(healthy)
    assert data["margin"] == th.margin == table.default("margin") == 2.0
    assert data["method"] == th.method
    np.testing.assert_array_equal(data["lower"], th.lower)
    np.testing.assert_array_equal(data["upper"], th.upper)
    assert data["config"] == json.loads(json.dumps(th.config))


def test_every_setting_has_one_option_with_the_tables_check():
    """Each setting's option is generated from the table: a bad value is refused the same way
    on every command that takes it (inspect --sample-time -1 too)."""
    for command in ("inspect", "residuals", "detect", "calibrate", "plot", "simulate"):
        args = [command, "x.csv", "--sample-time", "-1"]
        if command == "simulate":
            args = [command, "-o", "x.csv", "--sample-time", "-1"]
        result = run(*args, catch_exceptions=True)
        assert result.exit_code == 2, (command, result.output)
        assert "--sample-time" in result.stderr and "positive" in result.stderr, result.stderr
    for value in ("nan", "inf"):
        result = run("residuals", "x.csv", "--sample-time", value, catch_exceptions=True)
        assert result.exit_code == 2 and "positive" in result.stderr and value in result.stderr
    result = run("calibrate", "x.csv", "--margin", "nan", catch_exceptions=True)
    assert result.exit_code == 2 and "--margin" in result.stderr


def test_the_observer_settings_take_their_defaults_from_the_table():
    """Every field of ``ObserverConfig`` is declared ``= default("<its own name>")``, with the
    settings table's ``default``: no field has a default of its own."""
    from dataclasses import fields

    from tdofdi_cli import observer
    from tdofdi_cli.observer import ObserverConfig

    assert observer.default is table.default
    tree = ast.parse((PACKAGE / "observer.py").read_text(encoding="utf-8"))
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "ObserverConfig"]
    declared = {
        n.target.id: n.value
        for n in cls.body
        if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)
    }
    names = [f.name for f in fields(ObserverConfig)]
    assert "k1" in names and "friction" in names
    for name in names:
        value = declared[name]
        assert (
            isinstance(value, ast.Call)
            and isinstance(value.func, ast.Name)
            and value.func.id == "default"
            and [ast.literal_eval(a) for a in value.args] == [name]
            and not value.keywords
        ), f"ObserverConfig.{name} = {ast.unparse(value) if value else None}"


def _imports(path: Path) -> set[str]:
    """tdofdi_cli modules imported anywhere in a file (lazy imports included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.startswith("tdofdi_cli"):
                out.add(node.module)
                for alias in node.names:  # from tdofdi_cli import channels
                    sub = f"{node.module}.{alias.name}"
                    if (PACKAGE.parent / (sub.replace(".", "/") + ".py")).exists():
                        out.add(sub)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("tdofdi_cli")}
    return out


def _module(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def test_no_import_cycles_lazy_imports_included():
    graph = {_module(p): _imports(p) for p in PACKAGE.rglob("*.py")}
    # a module depends on the package __init__ files above it only through its own imports
    for mod in graph:
        graph[mod] = {d for d in graph[mod] if d in graph and d != mod}

    visiting: list[str] = []
    done: set[str] = set()

    def visit(m: str) -> None:
        if m in done:
            return
        if m in visiting:
            cycle = visiting[visiting.index(m) :] + [m]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        visiting.append(m)
        for d in sorted(graph[m]):
            visit(d)
        visiting.pop()
        done.add(m)

    for m in sorted(graph):
        visit(m)


def test_the_core_never_imports_click():
    for path in PACKAGE.rglob("*.py"):
        if "cli" in path.relative_to(PACKAGE).parts[:1]:
            continue
        assert "click" not in {n.split(".")[0] for n in _imports_all(path)}, f"{path} imports click"


def test_no_module_reaches_into_another_modules_private_names():
    """``x._name`` only on ``self``/``cls`` (the class's own), never on an object of another
    module, and no module imports another's private names: what modules share is public
    (``model.to_log``, not ``model._to_log``)."""
    found = []
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not (isinstance(node, ast.Attribute) and node.attr.startswith("_")):
                continue
            if node.attr.startswith("__") or not isinstance(node.value, ast.Name):
                continue
            if node.value.id in ("self", "cls", "sys", "os"):
                continue
            found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.value.id}.{node.attr}")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("tdofdi_cli"):
                private = [a.name for a in node.names if a.name.startswith("_")]
                private = [name for name in private if name != "__version__"]
                if private:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} imports {private}")
    assert not found, "private names used across objects: " + ", ".join(found)


def _imports_all(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


@pytest.mark.parametrize("command", ["inspect", "residuals", "calibrate", "detect", "plot"])
def test_verbosity_options_on_every_subcommand(command):
    result = run(command, "-q", "-v", "--help", catch_exceptions=True)
    assert result.exit_code == 0 and "--quiet" in result.output and "--verbose" in result.output


def test_verbose_shows_the_core_log(logs):
    result = run("residuals", "-v", logs["healthy0"], catch_exceptions=True)
    assert result.exit_code == 0
    assert "tdofdi: model puma560" in result.stderr
    quiet = run("residuals", logs["healthy0"], catch_exceptions=True)
    assert "model puma560" not in quiet.stderr
