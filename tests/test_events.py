"""The report's events after detection (``tdofdi_cli.events``): which later events are a
fault's end, a fault of their own, or its consequences."""

from __future__ import annotations

import numpy as np

from tdofdi_cli.events import _ends


def _event(joint: str, type_: str, onset: float, **extra) -> dict:
    return {"joint": joint, "type": type_, "onset_offset": onset, "size": 1.0, **extra}


def test_an_actuator_event_during_a_sensor_fault_of_its_joint_is_its_consequence():
    drift = _event("joint5", "sensor", 2.0)
    ramp = _event("joint5", "actuator", 3.8)
    faults, alarms = _ends([drift, ramp], [])
    assert faults == [drift]
    assert [(a["joint"], a["type"], a["caused_by"]) for a in alarms] == [
        ("joint5", "sensor", "joint5")
    ]


def test_an_actuator_event_after_the_sensor_fault_ended_or_on_another_joint_is_a_fault():
    bias = _event("joint5", "sensor", 2.0, end_offset=3.0)
    later = _event("joint5", "actuator", 3.5)
    other = _event("joint2", "actuator", 2.5)
    faults, alarms = _ends([bias, later, other], [])
    assert [f["joint"] + ":" + f["type"] for f in faults] == [
        "joint5:sensor",
        "joint2:actuator",
        "joint5:actuator",
    ]
    assert alarms == []


def test_a_sensor_event_after_an_actuator_fault_stays_a_fault():
    null = _event("joint3", "actuator", 1.0)
    bias = _event("joint3", "sensor", 1.5)
    faults, _ = _ends([null, bias], [])
    assert [f["type"] for f in faults] == ["actuator", "sensor"]


def test_an_actuator_event_of_another_joint_at_a_sensor_faults_onset_is_its_consequence():
    """A drifting reading on joint 2 moves joint 1's torque residual through M̂(q) from the
    same row (its onset then placed a row earlier, as an actuator's); an actuator event of
    another joint a quiet time later, or a sensor event, is a fault of its own."""
    drift = _event("joint2", "sensor", 0.963)
    coupled = _event("joint1", "actuator", 0.962)
    later = _event("joint3", "actuator", 1.2)
    faults, alarms = _ends([coupled, drift, later], [], quiet=0.05)
    assert [(f["joint"], f["type"]) for f in faults] == [
        ("joint2", "sensor"),
        ("joint3", "actuator"),
    ]
    assert [(a["joint"], a["type"], a["caused_by"]) for a in alarms] == [
        ("joint1", "sensor", "joint2")
    ]
    bias = _event("joint4", "sensor", 0.97)
    faults, _ = _ends([drift, bias], [], quiet=0.05)
    assert [f["joint"] for f in faults] == ["joint2", "joint4"]


def test_an_external_torque_without_residuals_in_its_rows_keeps_its_signature():
    """An event whose momentum residuals are all NaN in its rows (right after a gap, on a
    short log) is sized from what it has, never an error."""
    import numpy as np

    from tdofdi_cli.detect import Signature, _external
    from tdofdi_cli.thresholds import Thresholds

    n = 2
    stats = np.full((10, 2 * n), np.nan)
    stats[:, 0] = 1e-3
    th = Thresholds.__new__(Thresholds)
    object.__setattr__(th, "lower", -np.ones(2 * n))
    object.__setattr__(th, "upper", np.ones(2 * n))
    sig = Signature(0, "sensor", 1e-3, "rad", None, 0.0)
    assert _external(sig, stats, th, slice(0, 10), n) == sig
    stats[4, n + 1] = -3.0
    out = _external(sig, stats, th, slice(0, 10), n)
    assert (out.joint, out.type, out.size) == (1, "actuator", -3.0)


def test_the_rise_of_r_is_found_reading_back_from_the_crossing_only() -> None:
    """:func:`rise_start` against the rule read sample by sample from the crossing (back
    while r keeps its sign and over a tenth of r(k)), on random residuals with NaN, rises
    longer than a piece and floors; and the rows before the rise are never read."""
    from tdofdi_cli.detect import RISE_PIECE, rise_start

    def by_sample(r: np.ndarray, k: int, floor: int) -> int:
        x = np.nan_to_num(r, nan=0.0)
        if x[k] == 0:
            return k
        i = k
        while i > floor and np.sign(x[i - 1]) == np.sign(x[k]) and abs(x[i - 1]) > 0.1 * abs(x[k]):
            i -= 1
        return i

    rng = np.random.default_rng(5)
    for _ in range(300):
        N = int(rng.integers(2, 4 * RISE_PIECE))
        r = rng.normal(0.0, 0.2, N)
        a = int(rng.integers(0, N))
        r[a:] += rng.choice([-1.0, 1.0]) * (1 - np.exp(-np.arange(N - a) / rng.uniform(1, 300)))
        r[rng.random(N) < 0.01] = np.nan
        k = int(rng.integers(0, N))
        floor = int(rng.integers(0, k + 1)) if rng.random() < 0.5 else 0
        assert rise_start(r, k, floor) == by_sample(r, k, floor)

    class Watched(np.ndarray):
        lowest = 10**9

        def __getitem__(self, key):
            if isinstance(key, slice):
                Watched.lowest = min(Watched.lowest, key.start or 0)
            return np.asarray(self).__getitem__(key)

    r = np.r_[np.zeros(100_000), np.ones(50)].view(Watched)
    assert rise_start(r, len(r) - 1) == 100_000
    assert Watched.lowest >= 100_000 - RISE_PIECE


def test_a_fault_again_or_an_echo_of_the_slow_channel_is_an_alarm() -> None:
    """:func:`detect._attribute`, the fault-or-alarm rule of an event: a (joint, class)
    first seen is a fault; seen again, an alarm of its own joint; an event the slow channel
    starts within its memory of the last fault is that fault's echo (dropped on the fault's
    joint, an alarm caused by it on another), unless e changed anew after the last event
    (``fresh``)."""
    from types import SimpleNamespace

    from tdofdi_cli.detect import Signature, _attribute, _Before

    time = np.arange(10_000) * 1e-3
    cx = SimpleNamespace(res=SimpleNamespace(time=time, joints=("a", "b")), quiet=0.01)

    def event(joint: int, type_: str = "actuator", size: float = 1.0) -> tuple:
        sig = Signature(joint=joint, type=type_, size=size, unit="N m", rate=None, persistence=1)
        return sig, {"joint": ("a", "b")[joint], "type": type_}

    before, faults, alarms = _Before(), [], []
    sig, primary = event(0)
    _attribute(cx, before, primary, sig, "r_tau", False, 100, 200, faults, alarms)
    assert faults == [primary] and not alarms
    assert before.last_fault == (time[200], "a") and before.previous_end == 200
    sig, primary = event(0)  # the same joint and class again, long after: its recurrence
    _attribute(cx, before, primary, sig, "r_tau", False, 5000, 5100, faults, alarms)
    assert alarms == [primary] and primary["caused_by"] == "a" and "echo" not in primary
    sig, primary = event(0, "sensor")  # the slow channel right after, on the fault's joint
    _attribute(cx, before, primary, sig, "s_tau", False, 5200, 5300, faults, alarms)
    assert len(faults) == 1 and len(alarms) == 1 and before.last_fault == (time[5100], "a")
    sig, primary = event(1, "sensor")  # ... and on another joint: an alarm the fault caused
    _attribute(cx, before, primary, sig, "s_tau", False, 5200, 5300, faults, alarms)
    assert alarms[-1] is primary and primary == {**primary, "caused_by": "a", "echo": True}
    assert before.last_fault == (time[5100], "a")  # an echo leaves the last fault as it was
    sig, primary = event(1, "sensor")  # a change of e after the last event: a new fault
    _attribute(cx, before, primary, sig, "s_tau", True, 5400, 5500, faults, alarms)
    assert faults[-1] is primary and before.last_fault == (time[5500], "b")
