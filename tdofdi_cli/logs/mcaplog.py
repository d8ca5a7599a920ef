"""MCAP files, streamed record by record (mcap's StreamReader), so that a truncated or damaged
file still yields every message before the damage.

Channels with ``cdr`` (ROS 2), ``ros1`` and ``json`` message encodings are read; the schema
(``ros2msg``/``ros1msg`` definition, or a JSON schema) gives the type name and, for types
outside rosbags' typestores, the definition.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

from tdofdi_cli.logs.topics import Channel, Damage

_ENCODINGS = {"cdr": "cdr", "ros1": "ros1", "json": "json"}


def _short(err: BaseException) -> str:
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def mcap_stream(fh, damage: Damage) -> Iterator[tuple[str, Any]]:
    """Yield ("channel", (id, Channel)) and ("message", (id, log_ns, data)) from an open file."""
    from mcap.records import Channel as McapChannel
    from mcap.records import DataEnd, Footer, Message, Schema, Statistics
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Any] = {}
    ended = False
    reader = StreamReader(fh, skip_magic=False, emit_chunks=False)
    try:
        for rec in reader.records:
            # Position after the last whole record (a chunk is read whole before its messages).
            damage.bytes_read = fh.tell()
            if isinstance(rec, Message):
                yield "message", (rec.channel_id, rec.log_time, rec.data)
            elif isinstance(rec, McapChannel):
                schema = schemas.get(rec.schema_id)
                name = schema.name if schema is not None else rec.topic
                msgdef = None
                if schema is not None and schema.encoding in ("ros2msg", "ros1msg"):
                    msgdef = schema.data.decode("utf-8", errors="replace")
                enc = _ENCODINGS.get(rec.message_encoding, rec.message_encoding or "other")
                yield "channel", (rec.id, Channel(rec.topic, name, enc, msgdef))
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Statistics):
                damage.expected_messages = rec.message_count
            elif isinstance(rec, (DataEnd, Footer)):
                ended = True
                damage.bytes_read = fh.tell()
    except Exception as err:  # the mcap library raises many kinds on damaged bytes
        damage.error = _short(err)
        return
    if not ended:
        damage.error = "no end-of-data record: the file is truncated"


def open_mcap(path: str, damage: Damage) -> Iterator[tuple[str, Any]]:
    damage.bytes_total += os.path.getsize(path)
    with open(path, "rb") as fh:
        yield from mcap_stream(fh, damage)
