"""Recognise a log's format from its content (magic bytes), not its name."""

from __future__ import annotations

import os

from tdofdi_cli.errors import BadLog

EXPECTED = (
    "expected a CSV text log, an MCAP file, a ROS 1 bag (#ROSBAG V2.0), a ROS 2 bag folder "
    "(with metadata.yaml) or a ROS 2 .db3 (SQLite) file"
)

MAGIC = {
    b"\x89MCAP": "mcap",
    b"#ROSBAG V2.0": "bag",
    b"SQLite format 3\x00": "db3",
}


def sniff(path: str) -> str:
    """One of ``csv``, ``mcap``, ``bag``, ``rosbag2`` (a folder) or ``db3``; BadLog otherwise."""
    if path == "-":
        return "csv"
    if os.path.isdir(path):
        if os.path.isfile(os.path.join(path, "metadata.yaml")):
            return "rosbag2"
        raise BadLog(f"{path}: a folder without metadata.yaml is not a ROS 2 bag; {EXPECTED}")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except FileNotFoundError as err:
        raise BadLog(f"{path}: no such file") from err
    except OSError as err:
        raise BadLog(f"{path}: cannot read ({err.strerror or err})") from err
    if not head:
        raise BadLog(f"{path}: empty file; {EXPECTED}")
    for magic, fmt in MAGIC.items():
        if head.startswith(magic):
            return fmt
    if os.path.basename(path) == "metadata.yaml":
        return "rosbag2"
    if b"\x00" not in head:
        try:
            text = head.decode("utf-8")
        except UnicodeDecodeError:
            text = ""
            if len(head) == 4096:  # a multi-byte character cut at the end
                try:
                    text = head[:-3].decode("utf-8")
                except UnicodeDecodeError:
                    text = ""
        printable = sum(ch.isprintable() or ch in "\r\n\t" for ch in text)
        if text and printable >= 0.99 * len(text):
            return "csv"
    raise BadLog(f"{path}: not a log tdofdi can read; {EXPECTED}")
