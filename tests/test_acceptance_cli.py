"""Acceptance through the command line, as a user runs it: every log a file on disk,
``tdofdi calibrate`` and ``tdofdi detect`` with their defaults (only the robot's model and
CSV columns named), on separate files (the harness: ``tests/cli_acceptance.py``; the same
cases with the paper's rule beside ours, delays and the calibrate summary:
``python benchmarks/detection.py``).

- the simulated matrix, T = 1 ms and 5 ms: 8 fault-free calibration runs on random
  trajectories; 5 unseen fault-free runs; every joint (at 5 ms: joints 1, 5 and 6, see
  :data:`AT_5MS`) x 9 fault modes (bias, drift, slow drift, freeze, null, scale, offset, a
  0.3 s ramp, a push on the arm at rest) on other trajectories and seeds; the paper's
  experiments;
- the real Panda log as two files: the first half calibrates, the second is detected as
  recorded and with a sensor bias, a sensor drift and a torque offset written into it;
- the real Kinova Gen3 recordings: four calibrate, three are detected as recorded and with
  faults written into them;
- the friction class: a URDF without friction (UR5e), a robot with 12-20 N m of Coulomb
  friction on the big joints, a sub-sampled ~94 Hz logger, 4-decimal positions: calibrate
  identifies the friction, unseen runs stay healthy, pushes at rest are found.
"""

from __future__ import annotations

from typing import Any

import pytest

from . import cli_acceptance as acc


def _by_label(outs: list[acc.Outcome]) -> dict[str, acc.Outcome]:
    return {o.truth.label: o for o in outs}


# -- simulated -------------------------------------------------------------------------------
# The matrix's joints at 5 ms (0-based), each case the same run as in the whole matrix: every
# joint runs at 1 ms, through the same code at both sample times (T is a parameter of the
# observer, the channels' windows and the thresholds, none of which is per joint). Kept at
# 5 ms: the base (joint 1, the most load; its ramp is among the claims), joint 5 (where 5 ms
# differs: a 1 N m offset is missed and a push is found at its release) and joint 6 (the
# other claimed ramp, the least load).
AT_5MS = (0, 4, 5)


def joints_at(T: float) -> tuple[int, ...]:
    return tuple(range(6)) if T < 2e-3 else AT_5MS


# The simulated matrix is the heaviest acceptance run (8 calibration runs, 40-70 simulated
# logs per sample time): run with ``-m slow``, as CI does. The quick suite's calibrate and
# detect through the command line on simulated closed-loop logs: test_calibrate_detect_cli.py.
@pytest.fixture(
    scope="module",
    params=[
        pytest.param(1e-3, id="T=1ms", marks=pytest.mark.slow),
        pytest.param(5e-3, id="T=5ms", marks=pytest.mark.slow),
    ],
)
def sim(request: Any, tmp_path_factory: Any) -> tuple[float, dict[str, Any], str, list[Any]]:
    T = float(request.param)
    folder = tmp_path_factory.mktemp(f"sim-{T * 1e3:g}ms")
    cal = acc.sim_calibration(folder, T)
    th = folder / "thresholds.json"
    data, err = acc.calibrate(cal, th)
    matrix = acc.sim_matrix(folder, T, only=joints_at(T))
    cases = {**acc.sim_healthy(folder, T), **matrix, **acc.sim_paper(folder, T)}
    return T, data, err, acc.outcomes(th, cases)


def test_calibrate_defaults_record_the_method_and_its_bounds(sim: Any) -> None:
    T, data, err, _ = sim
    assert data["method"] == "peak" and data["margin"] == 2.0
    assert data["config"]["observer"]["observer"] == "momentum"
    stats = data["statistics"]
    assert data["lower"] == [-x for x in data["upper"]]  # symmetric
    assert len(data["spread"]) == len(data["components"])
    assert data["components"][-1] == "h_tau.joint6"
    assert set(stats["envelope"]) == {"speed", "acceleration", "torque"}
    assert not any(x["outlier"] for x in data["leave_one_out"])


def test_unseen_fault_free_runs_raise_no_fault(sim: Any) -> None:
    _, _, _, outs = sim
    healthy = [o for o in outs if o.truth.joint is None]
    assert len(healthy) == 6
    assert [o.truth.label for o in healthy if o.report["faults"]] == []


def test_no_fault_is_reported_before_the_injected_one(sim: Any) -> None:
    """None, except on a joint the report warns left the calibrated envelope (the fault log
    of a 40 N m push on joint 2 moves joint 1 45 % faster than any calibration run did, and
    the momentum residual carries the model error of that motion past its bound: the report
    says the thresholds may not hold there)."""
    _, _, _, outs = sim
    early = [o for o in outs if o.truth.joint is not None and o.false_alarm]
    assert [o.truth.label for o in early if o.unwarned_false_alarm] == []
    assert len(early) <= 2, [o.truth.label for o in early]


# Modes every joint shows as the right joint and type at both sample times with the defaults.
# The others are missed on some joints, or (a slow drift) seen as the right joint's actuator.
FIRM = ("bias", "drift", "freeze", "null", "push at rest")


def _released(o: acc.Outcome) -> bool:
    """A push found as it is released (its fall starts 0.3 s before its end)."""
    spec = o.truth.label.split("(")[1].rstrip(")")
    if "push=" not in spec or "-" not in spec.split("@")[1]:
        return False
    end = float(spec.split("@")[1].split("-")[1])
    return o.first is not None and abs(o.first["onset_offset"] - (end - 0.3)) <= 0.1


def test_the_matrix_finds_and_isolates_the_faults(sim: Any) -> None:
    """Right joint and type, onset within 10 ms (2 periods at 5 ms) of the injection, for
    steps; within 0.1 s of the start of a ramp or a push (or of its release: the 4 N m push on
    joint 5 at 5 ms). Measured with the defaults (``benchmarks/detection.py``, friction
    identified by calibrate): 50/54 right at 1 ms, 49/54 at 5 ms; missed are the slow ramps on
    joints 2-5 (the healthy slow channel carries the unknown payload's torque), 5 mrad/s drifts
    on most joints (where the arm holds still, the drift's velocity passes through the
    identified Coulomb term F_c tanh(v/v_ε) and a drift on joints 1 and 6 is reported as that
    joint's actuator fault, on s_tau), scale=0.4 on joint 4 at rest, 1 N m on joint 5 at 5 ms.
    At 5 ms the test runs joints 1, 5 and 6 (:data:`AT_5MS`), 27 cases, and allows half the
    misses."""
    T, _, _, outs = sim
    cases = [o for o in outs if o.truth.joint is not None and not o.truth.label.startswith("paper")]
    assert len(cases) == 9 * len(joints_at(T))
    wrong = [(o.truth.label, o.first) for o in cases if not o.correct]
    # a case whose earlier faults are all on joints the report warns left the calibrated
    # envelope ("the thresholds may not hold there") is a miss of the budget, not a firm one
    warned = {o.truth.label for o in cases if o.false_alarm and not o.unwarned_false_alarm}
    firm = [w for w in wrong if w[0].split(" (")[0].split(" ", 1)[1] in FIRM]
    assert [w for w in firm if w[0] not in warned] == [], firm
    # a miss is healthy, a slow drift seen as an actuator fault (see above), or warned
    for o in cases:
        if o.correct or o.truth.label in warned:
            continue
        assert o.report["status"] == "healthy" or (
            "slow drift" in o.truth.label
            and all(f["type"] == "actuator" for f in o.report["faults"])
        ), acc.summary([o])
    assert len(wrong) <= 12 * len(cases) // 54, wrong  # 12 of 54 cases
    for o in cases:
        if not o.correct:
            continue
        slow = any(m in o.truth.label for m in ("ramp", "push"))
        most = (0.1 if slow else max(0.01, 2 * T)) + 1e-9
        early = acc.EARLY_RISING if slow else acc.EARLY
        assert o.delay is not None and (-early <= o.delay <= most or _released(o)), acc.summary([o])


def test_pushes_at_rest_and_ramps_are_caught_with_the_defaults(sim: Any) -> None:
    """A push on the arm at rest (4x the joint's load over 0.3 s) on every joint
    (at 5 ms: every joint of :data:`AT_5MS`), and the 0.3 s ramps on the base joint (10 N m)
    and joint 6, found with the command-line defaults, on the slow or filtered channel, onset
    at the start of the change."""
    T, _, _, outs = sim
    slow = [o for o in outs if "push at rest" in o.truth.label or "ramp" in o.truth.label]
    found = {o.truth.label.split(" (")[0] for o in slow if o.correct and not o.unwarned_false_alarm}
    # (but where the report warns that the motion left the calibrated envelope before the
    # push: the faults there are that motion's)
    warned = {
        o.truth.label.split(" (")[0]
        for o in slow
        if o.false_alarm and not o.unwarned_false_alarm and not o.correct
    }
    want = {f"joint{j + 1} push at rest" for j in joints_at(T)} | {"joint1 ramp", "joint6 ramp"}
    want -= warned
    assert want <= found, sorted(want - found)
    for o in slow:
        if o.correct:
            assert o.first is not None and o.first["channel"] in ("r_tau", "s_tau", "f_tau")
            early = acc.EARLY_RISING
            assert o.delay is not None and (-early <= o.delay <= 0.1 or _released(o))


def test_the_papers_experiments(sim: Any) -> None:
    T, _, _, outs = sim
    by = _by_label(outs)
    assert by["paper fault-free"].report["status"] == "healthy"
    drift = by["paper drift joint5"].first
    assert drift is not None and (drift["joint"], drift["type"]) == ("joint5", "sensor")
    assert 2.0 <= drift["onset_offset"] <= 2.0 + 0.010
    assert drift["rate"] == pytest.approx(0.1, rel=0.25)
    for j in ("joint5", "joint2"):
        null = by[f"paper null {j}"].first
        assert null is not None and (null["joint"], null["type"]) == (j, "actuator")
        # from the row the torque failed on (the fault's own instant, 2 s) to 10 ms after
        # (4 periods at 5 ms: the momentum residual's lag at that step)
        assert 2.0 - 1e-9 <= null["onset_offset"] <= 2.0 + max(0.010, 4 * T) + 1e-9


# -- the real Panda log in two files -----------------------------------------------------------
@pytest.fixture(scope="module")
def panda(tmp_path_factory: Any) -> tuple[dict[str, Any], dict[str, acc.Outcome]]:
    folder = tmp_path_factory.mktemp("panda")
    first, cases = acc.panda_files(folder)
    th = folder / "thresholds.json"
    data, _ = acc.calibrate([first], th, *acc.PANDA_MODEL)
    return data, _by_label(acc.outcomes(th, cases))


def test_panda_second_half_is_healthy(panda: Any) -> None:
    _, by = panda
    rep = by["healthy"].report
    assert rep["status"] == "healthy", rep["faults"]
    assert max(j["peak_over_threshold"] for j in rep["joints"]) < 1.0


def test_panda_bias_and_offset_are_told_apart(panda: Any) -> None:
    """A sensor bias (joint 3) and a torque offset (joint 5) written into the real Panda log:
    each reported as its own kind of fault, with its size, within 10 ms, and no false
    alarm."""
    _, by = panda
    bias = by["sensor bias 5 mrad joint 3"]
    assert bias.correct and not bias.false_alarm, bias.report["faults"]
    assert bias.first is not None and bias.first["size"] == pytest.approx(0.005, rel=0.1)
    assert abs(bias.delay) <= 0.010  # type: ignore[arg-type]
    offset = by["actuator offset -5 N m joint 5"]
    assert offset.correct and not offset.false_alarm, offset.report["faults"]
    assert offset.first is not None and offset.first["size"] == pytest.approx(-5.0, rel=0.3)
    assert abs(offset.delay) <= 0.010  # type: ignore[arg-type]


def test_panda_drift_raises_no_false_fault(panda: Any) -> None:
    """A 0.02 rad/s drift written into the readings (and the velocities, from the same
    encoder) shows only at its kink, 20 N m on joint 2 for one sample, under that joint's
    bound: missed, but never reported as another fault."""
    _, by = panda
    drift = by["sensor drift 0.02 rad/s joint 2"]
    assert not drift.false_alarm
    assert drift.report["status"] == "healthy" or drift.correct


# -- the Kinova Gen3 recordings ----------------------------------------------------------------
@pytest.fixture(scope="module")
def kinova(tmp_path_factory: Any) -> tuple[dict[str, Any], list[acc.Outcome]]:
    folder = tmp_path_factory.mktemp("kinova")
    cal, cases = acc.kinova_files(folder)
    th = folder / "thresholds.json"
    data, _ = acc.calibrate(cal, th, *acc.KINOVA_MODEL)
    return data, acc.outcomes(th, cases, *acc.KINOVA_READ)


def test_kinova_recordings_not_calibrated_on_are_healthy(kinova: Any) -> None:
    _, outs = kinova
    healthy = [o for o in outs if o.truth.joint is None]
    assert len(healthy) == len(acc.KINOVA_DETECTION)
    assert [o.truth.label for o in healthy if o.report["faults"]] == []


def test_kinova_injected_faults(kinova: Any) -> None:
    """What this robot's residuals can tell (TorqueCur as the torque, no friction in the
    URDF, positions against a jittery sample-index clock): a 20 N m offset on a wrist joint
    and a 20 mrad bias on the shoulder, in every recording; smaller faults (5 mrad, 5 and
    10 N m) and every offset on the shoulder up to 100 N m (whose healthy f_tau reaches 340 N m
    in the excitation recordings) are missed, never reported before their onset."""
    _, outs = kinova
    for o in outs:
        assert not o.false_alarm, (o.truth.label, o.report["faults"])
    wrist = [o for o in outs if "+20 N m joint 6" in o.truth.label]
    assert len(wrist) == 3 and all(o.correct for o in wrist), [o.report["faults"] for o in wrist]
    bias = [o for o in outs if "bias 20 mrad" in o.truth.label]
    # (in RunTrajectory1, whose joints 2-7 move as one, the bias is put on joint 3)
    assert len(bias) == 3 and sum(o.correct for o in bias) >= 2, [o.report["faults"] for o in bias]


# -- the friction class: a URDF without friction, a robot with 10-20 N m of Coulomb friction ---
# A class sweep of 14 simulated runs: ``-m slow``. The quick suite's friction identification
# through the command line: test_friction_fit.py.
@pytest.fixture(scope="module")
def friction_class(tmp_path_factory: Any) -> tuple[dict[str, Any], dict[str, acc.Outcome]]:
    """UR5e model (its URDF has no friction), true joints with F_c 15 / 20 / 12 N m on the
    big joints, a 500 Hz controller logged every 5 or 6 periods (~94 Hz), 4-decimal
    positions, 0.5 N m torque noise (:class:`acc.ClassPlant`): calibrate on 8 fault-free
    runs, detect 3 unseen ones and a push at rest on each big joint (40-60 N m over 0.3 s)."""
    folder = tmp_path_factory.mktemp("class")
    cal, cases = acc.class_cases(
        acc.ClassPlant(), folder, seed=1, healthy=3, modes=("push at rest",)
    )
    th = folder / "thresholds.json"
    data, _ = acc.calibrate(cal, th, "--robot", "ur5e")
    return data, _by_label(acc.outcomes(th, cases))


@pytest.mark.slow
def test_class_calibration_learns_the_joint_friction(friction_class: Any) -> None:
    data, _ = friction_class
    observer = data["config"]["observer"]
    assert observer["friction"] == "fit"
    fit = observer["friction_fit"]
    true = acc.ClassPlant().coulomb
    for j in range(3):  # the big joints: within 35 % of the robot's Coulomb friction
        assert fit["identified"][j]
        assert 0.65 * true[j] <= fit["coulomb"][j] <= 1.35 * true[j], fit
        assert fit["rms_after"][j] < fit["rms_before"][j]


@pytest.mark.slow
def test_class_healthy_runs_stay_healthy_and_pushes_are_caught(friction_class: Any) -> None:
    _, outs = friction_class
    healthy = [o for o in outs.values() if o.truth.joint is None]
    assert len(healthy) == 3 and all(o.report["status"] == "healthy" for o in healthy)
    pushes = [o for o in outs.values() if o.truth.joint is not None]
    assert len(pushes) == 3
    for o in pushes:
        assert o.correct and not o.false_alarm, acc.summary([o])
        assert o.first is not None and o.first["channel"] in ("r_tau", "s_tau")
        # the onset is placed at the start of the push, not where the residual caught up
        # (within 0.1 s and a logged step of ~11 ms)
        assert o.delay is not None and -acc.EARLY_RISING <= o.delay <= 0.111, acc.summary([o])
