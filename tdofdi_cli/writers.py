"""Log writers: a simulated run (or any :class:`JointLog`) as CSV, MCAP, ROS 1 or ROS 2 bags.

Formats (:data:`FORMATS`), chosen from the output name by :func:`format_for`:

- ``csv`` (``*.csv``): INTERFACE.md's convention: ``time`` (s), ``pos.<joint>`` (rad),
  ``tau.<joint>`` (N m, the command), ``vel.<joint>`` (rad/s) when the run logs velocities.
  Numbers are written in Python's shortest round-trip form, so a reader gets the same doubles.
- ``mcap`` (``*.mcap``): ROS 2 profile, CDR-encoded messages, ``ros2msg`` schemas.
- ``bag`` (``*.bag``): ROS 1 bag (rosbag format 2.0).
- ``rosbag2-sqlite3`` / ``rosbag2-mcap``: a ROS 2 bag folder (metadata.yaml and one storage file).

Every bag-like format has the ROS-conventional topics:

- :data:`JOINT_STATES_TOPIC` ``/joint_states``, ``sensor_msgs/JointState``: header stamp = the
  sample time t_k, ``name`` = the joints in log order, ``position`` (rad), ``velocity`` (rad/s)
  only when the run logs velocities (empty otherwise), ``effort`` empty. Recorded (log time)
  :data:`STATE_LATENCY` T after the stamp.
- :data:`COMMAND_TOPIC` ``/effort_controller/commands``, ``std_msgs/Float64MultiArray``: the
  command u(k) in log joint order (the layout of ros2_control's forward command controller:
  no dimensions), published by the controller after it read sample k: log time t_k +
  :data:`COMMAND_LATENCY` T, so the command of sample k is the first command at or after that
  sample's JointState (a reader's ``next`` pairing).

``write_log(..., receive_delays=(state, command))`` replaces both latencies by per-sample
delays (s after the stamp, one per sample each): a recorder that receives the command of a
period before or after its JointState at random.

Serialisation is rosbags' (typestores ``ros2_humble`` and ``ros1_noetic``); containers are
mcap's writer and rosbags' bag writers. Runs from the simulator also carry their truth (the
injected faults) as MCAP metadata ``tdofdi`` and as rosbag2 custom data ``tdofdi.truth``.

Outputs are written into a temporary sibling and renamed into place, so a failed write leaves
nothing behind and never destroys an existing log; a device or FIFO (``/dev/null``) is written
into, never replaced (:mod:`tdofdi_cli.outputs`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tdofdi_cli.errors import BadOptions
from tdofdi_cli.logs.types import JointLog

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from tdofdi_cli.simulate.run import SimResult

FORMATS = ("csv", "mcap", "bag", "rosbag2-sqlite3", "rosbag2-mcap")
DIRECTORY_FORMATS = ("rosbag2-sqlite3", "rosbag2-mcap")
_SUFFIXES = {".csv": "csv", ".mcap": "mcap", ".bag": "bag"}

JOINT_STATES_TOPIC = "/joint_states"
COMMAND_TOPIC = "/effort_controller/commands"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
COMMAND_TYPE = "std_msgs/msg/Float64MultiArray"
# Log (receive) time after the header stamp, as fractions of the sample time T: the recorder
# receives the JointState shortly after the sample, and the command the controller computed
# from it a little later (0.05 ms and 0.2 ms at T = 1 ms).
STATE_LATENCY = 0.05
COMMAND_LATENCY = 0.2
# Realistic epoch for bags when the run starts at t = 0 (2023-11-14T22:13:20Z).
DEFAULT_BAG_START = 1.7e9


def format_for(path: str | os.PathLike[str], format: str | None = None) -> str:
    """The output format: ``format`` if given, else from the name's suffix."""
    if format is not None:
        if format not in FORMATS:
            raise BadOptions(f"unknown log format {format!r}; formats: {', '.join(FORMATS)}")
        return format
    suffix = Path(path).suffix.lower()
    if suffix in _SUFFIXES:
        return _SUFFIXES[suffix]
    raise BadOptions(
        f"cannot tell the log format of {os.fspath(path)!r} from its name: use a .csv, .mcap "
        "or .bag name, or a ROS 2 bag folder with --format rosbag2-sqlite3 or rosbag2-mcap"
    )


@dataclass(frozen=True)
class _Samples:
    joints: tuple[str, ...]
    stamps_ns: np.ndarray  # int64, log time of each sample
    time: np.ndarray  # float s, log time of each sample (CSV)
    position: np.ndarray
    torque: np.ndarray
    velocity: np.ndarray | None
    sample_time: float
    metadata: dict[str, str]
    delays_ns: tuple[np.ndarray, np.ndarray] | None = None  # state, command receive delays


def _samples(source: SimResult | JointLog, start_time: float | None) -> _Samples:
    if isinstance(source, JointLog):
        position, torque = source.position, source.torque
        metadata = {"generator": "tdofdi", "source": str(source.path)}
    else:  # a SimResult
        position, torque = source.q_measured, source.torque_command
        metadata = {"generator": "tdofdi simulate", "truth": json.dumps(source.truth())}
    t0 = float(source.start_time if start_time is None else start_time)
    rel = np.asarray(source.time, dtype=float)
    start_ns = int(round(t0 * 1e9))
    if start_ns < 0:
        raise BadOptions(f"start time {t0:g} s is before the epoch; bags cannot hold it")
    stamps = start_ns + np.round(rel * 1e9).astype(np.int64)
    return _Samples(
        joints=tuple(source.joints),
        stamps_ns=stamps,
        time=t0 + rel,
        position=np.asarray(position, dtype=float),
        torque=np.asarray(torque, dtype=float),
        velocity=None if source.velocity is None else np.asarray(source.velocity, dtype=float),
        sample_time=float(source.sample_time),
        metadata=metadata,
    )


def write_log(
    source: SimResult | JointLog,
    path: str | os.PathLike[str],
    format: str | None = None,
    *,
    overwrite: bool = False,
    start_time: float | None = None,
    receive_delays: tuple[np.ndarray, np.ndarray] | None = None,
) -> str:
    """Write ``source`` (a :class:`SimResult`: measured positions and commanded torques, or a
    :class:`JointLog`) to ``path``; returns the format written.

    ``format`` is one of :data:`FORMATS` (default: from the name, :func:`format_for`).
    ``start_time`` (s since the epoch) overrides the source's log time of the first sample.
    An existing ``path`` is refused unless ``overwrite``; an existing folder only when it is
    a ROS 2 bag (holds metadata.yaml), and then only the bag in it is replaced
    (:func:`_replace_bag`): the folder's other files stay.
    """
    from tdofdi_cli.outputs import check_name, is_device, why, write_device

    check_name(path)
    fmt = format_for(path, format)
    device = is_device(os.fspath(path))  # /dev/null, a FIFO: written into, never replaced
    if device and fmt in DIRECTORY_FORMATS:
        raise BadOptions(f"cannot write a ROS 2 bag folder into {os.fspath(path)}")
    target = Path(os.path.realpath(path)) if not device else Path(path)
    if (target.exists() or Path(path).is_symlink()) and not device:
        if not overwrite:
            raise BadOptions(f"{os.fspath(path)} exists; use --force to overwrite it")
        if target.is_dir() and not (target / "metadata.yaml").exists():
            raise BadOptions(f"{os.fspath(path)} is a folder but not a ROS 2 bag; not replacing it")
        if target.is_dir() and fmt not in DIRECTORY_FORMATS:
            raise BadOptions(f"cannot write {os.fspath(path)}: it is a folder (give a file name)")
    parent = target.parent
    if not parent.is_dir():
        raise BadOptions(f"cannot write {os.fspath(path)}: folder {parent} does not exist")
    samples = _samples(source, start_time)
    if receive_delays is not None:
        state, command = (np.asarray(d, dtype=float) for d in receive_delays)
        if state.shape != (len(samples.stamps_ns),) or command.shape != state.shape:
            raise BadOptions("receive delays: one state and one command delay per sample")
        samples = replace(
            samples,
            delays_ns=(
                np.round(state * 1e9).astype(np.int64),
                np.round(command * 1e9).astype(np.int64),
            ),
        )
    writer = {
        "csv": _write_csv,
        "mcap": _write_mcap,
        "bag": _write_bag,
        "rosbag2-sqlite3": _write_rosbag2,
        "rosbag2-mcap": _write_rosbag2,
    }[fmt]
    try:  # a short name: a legal long target name must not make the staging name too long
        staging = Path(tempfile.mkdtemp(prefix=".tdofdi-", dir=None if device else parent))
    except OSError as err:
        raise BadOptions(f"cannot write {os.fspath(path)}: {why(err)}") from err
    try:
        staged = staging / ("log" + target.suffix if device else target.name)
        writer(samples, staged, fmt)
        if device:
            write_device(os.fspath(path), os.fspath(staged))
        else:
            if target.is_dir():
                _replace_bag(staged, target)
            else:
                os.replace(staged, target)
    except BadOptions:
        raise
    except OSError as err:
        raise BadOptions(f"cannot write {os.fspath(path)}: {why(err)}") from err
    except Exception as err:
        raise BadOptions(f"cannot write {os.fspath(path)}: {type(err).__name__}: {err}") from err
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return fmt


# Names of the storage files of a ROS 2 bag (a file compressed by rosbag2 ends in .zstd).
STORAGE_SUFFIXES = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")


def _replace_bag(new: Path, folder: Path) -> None:
    """Put the ROS 2 bag written in the folder ``new`` in place of the bag in ``folder``,
    leaving every other file of ``folder`` as it was: the new storage files and then
    metadata.yaml are moved in (each replaced whole), then the old bag's storage files that
    the new one does not have are removed; only those its metadata.yaml named, inside the
    folder (symbolic links resolved) and named as storage files are."""
    from tdofdi_cli.errors import TdofdiError
    from tdofdi_cli.logs.bags import bag_metadata, named_files

    inside = os.path.realpath(folder).rstrip(os.sep) + os.sep
    try:
        named = named_files(folder, bag_metadata(folder))
    except TdofdiError:  # an unreadable metadata.yaml names nothing to remove
        named = []
    old = [
        f
        for f in named
        if os.path.realpath(f).startswith(inside) and f.name.endswith(STORAGE_SUFFIXES)
    ]
    written = sorted(p for p in new.iterdir() if p.name != "metadata.yaml")
    for f in written:
        os.replace(f, folder / f.name)
    os.replace(new / "metadata.yaml", folder / "metadata.yaml")
    kept = {os.path.realpath(folder / f.name) for f in written}
    for f in old:
        if os.path.realpath(f) not in kept and os.path.isfile(f):
            os.unlink(f)


# -- CSV ---------------------------------------------------------------------------------------
def _write_csv(s: _Samples, path: Path, fmt: str) -> None:
    header = ["time", *(f"pos.{j}" for j in s.joints), *(f"tau.{j}" for j in s.joints)]
    blocks = [s.time[:, None], s.position, s.torque]
    if s.velocity is not None:
        header += [f"vel.{j}" for j in s.joints]
        blocks.append(s.velocity)
    table = np.hstack(blocks).tolist()
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(header) + "\n")
        # repr: the shortest text that reads back as the same double.
        fh.writelines(",".join(map(repr, row)) + "\n" for row in table)


# -- messages ----------------------------------------------------------------------------------
@lru_cache(maxsize=2)
def _typestore(ros_version: int) -> Typestore:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if ros_version == 1 else Stores.ROS2_HUMBLE)


def _messages(s: _Samples, ros_version: int) -> Iterator[tuple[int, str, str, Any]]:
    """(log time ns, topic, message), sample by sample (in log-time order unless receive
    delays put a command before its JointState)."""
    ts = _typestore(ros_version)
    JointState = ts.types[JOINT_STATE_TYPE]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Array = ts.types[COMMAND_TYPE]
    Layout = ts.types["std_msgs/msg/MultiArrayLayout"]
    names = list(s.joints)
    empty = np.empty(0, dtype=np.float64)
    state_lag = int(round(STATE_LATENCY * s.sample_time * 1e9))
    command_lag = int(round(COMMAND_LATENCY * s.sample_time * 1e9))
    for k, stamp in enumerate(s.stamps_ns.tolist()):
        sec, nsec = divmod(stamp, 1_000_000_000)
        header_args: dict[str, Any] = {"stamp": Time(sec=sec, nanosec=nsec), "frame_id": ""}
        if ros_version == 1:
            header_args["seq"] = k
        state = JointState(
            header=Header(**header_args),
            name=names,
            position=np.ascontiguousarray(s.position[k]),
            velocity=empty if s.velocity is None else np.ascontiguousarray(s.velocity[k]),
            effort=empty,
        )
        if s.delays_ns is not None:
            state_lag, command_lag = int(s.delays_ns[0][k]), int(s.delays_ns[1][k])
        yield stamp + state_lag, JOINT_STATES_TOPIC, JOINT_STATE_TYPE, state
        command = Array(
            layout=Layout(dim=[], data_offset=0), data=np.ascontiguousarray(s.torque[k])
        )
        yield stamp + command_lag, COMMAND_TOPIC, COMMAND_TYPE, command


# -- MCAP (ROS 2) ------------------------------------------------------------------------------
def _write_mcap(s: _Samples, path: Path, fmt: str) -> None:
    from mcap.writer import Writer

    ts = _typestore(2)
    with open(path, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="tdofdi")
        channels = {}
        for topic, msgtype in (
            (JOINT_STATES_TOPIC, JOINT_STATE_TYPE),
            (COMMAND_TOPIC, COMMAND_TYPE),
        ):
            msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
            schema = writer.register_schema(
                name=msgtype, encoding="ros2msg", data=msgdef.encode("utf-8")
            )
            channels[topic] = writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema
            )
        sequence = dict.fromkeys(channels, 0)
        for log_time, topic, msgtype, msg in _messages(s, 2):
            writer.add_message(
                channels[topic],
                log_time=log_time,
                data=bytes(ts.serialize_cdr(msg, msgtype)),
                publish_time=log_time,
                sequence=sequence[topic],
            )
            sequence[topic] += 1
        writer.add_metadata("tdofdi", s.metadata)
        writer.finish()


# -- ROS 1 bag ---------------------------------------------------------------------------------
def _write_bag(s: _Samples, path: Path, fmt: str) -> None:
    from rosbags.rosbag1 import Writer

    ts = _typestore(1)
    with Writer(path) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=ts)
            for topic, msgtype in (
                (JOINT_STATES_TOPIC, JOINT_STATE_TYPE),
                (COMMAND_TOPIC, COMMAND_TYPE),
            )
        }
        for log_time, topic, msgtype, msg in _messages(s, 1):
            writer.write(conns[topic], log_time, ts.serialize_ros1(msg, msgtype))


# -- ROS 2 bag folder --------------------------------------------------------------------------
def _write_rosbag2(s: _Samples, path: Path, fmt: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore(2)
    plugin = StoragePlugin.MCAP if fmt == "rosbag2-mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=ts)
            for topic, msgtype in (
                (JOINT_STATES_TOPIC, JOINT_STATE_TYPE),
                (COMMAND_TOPIC, COMMAND_TYPE),
            )
        }
        for key, value in s.metadata.items():
            writer.set_custom_data(f"tdofdi.{key}", value)
        for log_time, topic, msgtype, msg in _messages(s, 2):
            writer.write(conns[topic], log_time, ts.serialize_cdr(msg, msgtype))
