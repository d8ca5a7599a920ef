"""``tdofdi demo``: the whole job on simulated runs of the built-in PUMA 560.

1. Simulate four fault-free runs (the paper's quintic trajectory, scaled and mirrored, with
   different noise seeds) and three test runs on an unseen trajectory: fault-free, the paper's
   first experiment (the joint-5 reading drifts at 0.1 rad/s from t = 2 s) and its second (the
   joint-5 actuator delivers no torque from t = 2 s). All are written as MCAP logs.
2. Calibrate thresholds from the fault-free runs, read back from their logs.
3. Detect on the test logs, write one figure and one residual MCAP per test log.
4. Compare each verdict with the injected fault.

Everything goes into one folder, with a ``tdofdi.toml`` so that ``tdofdi calibrate --force``
and ``tdofdi detect logs/*.mcap`` can be rerun there. Files the demo did not write are never
overwritten: the folder must be new or empty, or have been written by an earlier demo (the
list of its files is in ``.tdofdi-demo``).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tdofdi_cli.errors import BadOptions, OutputError
from tdofdi_cli.wallclock import plural

MARKER = ".tdofdi-demo"
DURATION = 4.0  # s per run
# Onsets within this many seconds after the injection count as right.
ONSET_TOLERANCE = 0.05


@dataclass(frozen=True)
class DemoRun:
    """A simulated run: ``scale`` multiplies the paper's Δq; ``fault`` a --fault spec."""

    name: str
    scale: float
    seed: int
    fault: str | None = None
    expect: tuple[str, str] | None = None  # (joint, type) of the fault to find

    @property
    def log(self) -> str:
        return f"logs/{self.name}.mcap"


CALIBRATION = (
    DemoRun("calibration-1", 1.0, 1),
    DemoRun("calibration-2", 0.7, 2),
    DemoRun("calibration-3", -0.8, 3),
    DemoRun("calibration-4", 0.5, 4),
)
TESTS = (
    DemoRun("healthy", 0.85, 11),
    DemoRun("sensor-drift", 0.85, 12, "sensor:joint5:drift=0.1@2.0", ("joint5", "sensor")),
    DemoRun("actuator-null", 0.85, 13, "actuator:joint5:null@2.0", ("joint5", "actuator")),
)
SETTINGS_TEXT = """\
# Written by tdofdi demo. In this folder:
#   tdofdi calibrate --force          # thresholds.json from the calibration logs
#   tdofdi detect logs/*.mcap         # the calibration logs healthy, the faulty ones not
robot = "puma560"
position_topic = "/joint_states"
torque_topic = "/effort_controller/commands"
calibration_logs = ["logs/calibration-*.mcap"]
thresholds = "thresholds.json"
"""


@dataclass
class DemoResult:
    folder: Path
    reports: list[dict[str, Any]]
    checks: list[str]  # per test run: what was expected and whether it was found
    ok: bool
    files: list[str] = field(default_factory=list)  # relative to folder
    seconds: float = 0.0


def planned_files() -> list[str]:
    """Every file the demo writes, relative to its folder."""
    files = [MARKER, "tdofdi.toml", "thresholds.json"]
    files += [r.log for r in CALIBRATION + TESTS]
    for r in TESTS:
        files += [f"figures/{r.name}.png", f"residuals/{r.name}.mcap"]
    return files


def prepare_folder(folder: Path, force: bool) -> None:
    """Create ``folder``, or check that the demo may write into it (see the module doc); an
    OutputError naming the folder and the cause when it cannot be written (read-only, a
    name too long)."""
    from tdofdi_cli.outputs import check_name, why

    check_name(folder)
    for rel in planned_files():
        check_name(folder / rel)
    try:
        _prepare_folder(folder, force)
    except OSError as err:
        raise OutputError(f"cannot write the demo into {folder}: {why(err)}") from err


def _prepare_folder(folder: Path, force: bool) -> None:
    if folder.exists() and not folder.is_dir():
        raise BadOptions(f"{folder} exists and is not a folder")
    if folder.is_dir() and any(folder.iterdir()):
        if not force:
            raise BadOptions(f"{folder} is not empty; use --force to write the demo into it")
        ours = set()
        if (folder / MARKER).is_file():
            ours = set((folder / MARKER).read_text(encoding="utf-8").split())
        for rel in planned_files():
            if (folder / rel).exists() and rel not in ours and rel != MARKER:
                raise BadOptions(f"{folder / rel} exists and was not written by tdofdi demo")
    for sub in ("", "logs", "figures", "residuals"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    (folder / MARKER).write_text("\n".join(planned_files()) + "\n", encoding="utf-8")


def _atomic_write(path: Path, data: str | bytes) -> None:
    """Write ``path`` through a temporary sibling: never a half-written file."""
    from tdofdi_cli.outputs import why

    tmp = path.with_name(f".{path.name}.tmp")
    try:
        if isinstance(data, str):
            tmp.write_text(data, encoding="utf-8")
        else:
            tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputError(f"cannot write {path}: {why(err)}") from err


def check(run: DemoRun, report: dict[str, Any]) -> tuple[bool, str]:
    """Whether the report of ``run`` finds what was injected, and a line saying so."""
    if run.expect is None:
        ok = report["status"] == "healthy"
        return ok, f"{run.name}: expected healthy, got {report['status']}"
    joint, kind = run.expect
    onset = float(run.fault.rsplit("@", 1)[1].split("-")[0])  # type: ignore[union-attr]
    got = report["faults"][0] if report["faults"] else None
    ok = (
        got is not None
        and (got["joint"], got["type"]) == (joint, kind)
        and 0 <= got["onset_offset"] - onset <= ONSET_TOLERANCE
    )
    found = (
        f"{got['type']} fault on {got['joint']} at {got['onset_offset']:.3f} s"
        if got is not None
        else report["status"]
    )
    return ok, f"{run.name}: injected {run.fault}, found {found}"


def run_demo(
    folder: Path, force: bool = False, say: Callable[[str], None] | None = None
) -> DemoResult:
    """Run the demo into ``folder``; ``say`` receives progress lines. Returns a DemoResult."""
    import numpy as np

    from tdofdi_cli.export import write_residuals_mcap
    from tdofdi_cli.pipeline import Analysis
    from tdofdi_cli.plot import save_residual_plot
    from tdofdi_cli.settings import resolve_settings
    from tdofdi_cli.simulate import PAPER_DQ, SimConfig, simulate
    from tdofdi_cli.thresholds import save_thresholds
    from tdofdi_cli.writers import DEFAULT_BAG_START, write_log

    say = say or (lambda _msg: None)
    t0 = time.perf_counter()
    prepare_folder(folder, force)
    _atomic_write(folder / "tdofdi.toml", SETTINGS_TEXT)
    settings = resolve_settings({}, str(folder / "tdofdi.toml"))
    analysis = Analysis(settings)
    model = analysis.model

    for run in CALIBRATION + TESTS:
        say(f"simulating {run.name}" + (f" ({run.fault})" if run.fault else ""))
        config = SimConfig(
            duration=DURATION,
            seed=run.seed,
            dq=tuple(float(x) for x in np.asarray(PAPER_DQ) * run.scale),
            faults=(run.fault,) if run.fault else (),
            start_time=DEFAULT_BAG_START,  # MCAP log times are epoch stamps, as a robot's
        )
        write_log(simulate(config, model=model), folder / run.log, overwrite=True)

    say(f"calibrating from {len(CALIBRATION)} fault-free logs")
    th = analysis.calibrate([str(folder / r.log) for r in CALIBRATION])
    detector = Analysis(settings, thresholds=th, model=model)
    alarms = sum(x["alarms"] for x in th.leave_one_out)
    say(f"leave-one-out check: {plural(alarms, 'alarm')} on the calibration logs")
    _atomic_write(folder / "thresholds.json", save_thresholds(th))

    reports, checks, ok = [], [], True
    for run in TESTS:
        say(f"detecting in {run.log}")
        result = detector.detect(str(folder / run.log))
        report, res = result.report, result.whole_residuals()
        report["log"] = run.log  # relative to the folder, as a user there would type it
        reports.append(report)
        good, line = check(run, report)
        ok &= good
        checks.append(("ok: " if good else "UNEXPECTED: ") + line)
        if res is None:
            continue
        figure = io.BytesIO()
        save_residual_plot(figure, res, th, report, title=f"tdofdi demo: {run.name}")
        _atomic_write(folder / "figures" / f"{run.name}.png", figure.getvalue())
        mcap = io.BytesIO()
        write_residuals_mcap(res, mcap, th, report)
        _atomic_write(folder / "residuals" / f"{run.name}.mcap", mcap.getvalue())
    return DemoResult(
        folder=folder,
        reports=reports,
        checks=checks,
        ok=ok,
        files=planned_files(),
        seconds=time.perf_counter() - t0,
    )
