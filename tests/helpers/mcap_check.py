"""A structural check of an MCAP file, after the checks `mcap doctor` makes, in Python for CI.

`mcap doctor` (the MCAP CLI) is not installable from a package registry here, so the tests run these
checks through the `mcap` reader: every record parses, every chunk's and the data section's CRC holds,
the file starts with a Header and ends with DataEnd, the summary and a Footer, every message's channel
and every channel's schema was defined first, log times never decrease on a channel, and the summary's
Statistics record counts exactly what the file holds.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from mcap.records import Channel, DataEnd, Footer, Header, Message, Schema, Statistics
from mcap.stream_reader import StreamReader


def mcap_problems(path: Path) -> list[str]:
    """What is structurally wrong with the MCAP file at ``path`` (empty when nothing is)."""
    with open(path, "rb") as f:
        try:
            records = list(StreamReader(f, validate_crcs=True).records)
        except Exception as exc:  # noqa: BLE001  (any reader error is a structural problem to report)
            return [f"{type(exc).__name__}: {exc}"]
    problems = []
    if not records or not isinstance(records[0], Header):
        problems.append("the file does not start with a Header record")
    if not any(isinstance(r, DataEnd) for r in records):
        problems.append("no DataEnd record")
    if not isinstance(records[-1], Footer):
        problems.append("the file does not end with a Footer record")
    schemas, channels, statistics = {0}, set(), []
    counts: Counter[int] = Counter()
    last_time: dict[int, int] = {}
    times = []
    for record in records:
        if isinstance(record, Schema):
            schemas.add(record.id)
        elif isinstance(record, Channel):
            if record.schema_id not in schemas:
                problems.append(f"channel {record.topic!r} names schema {record.schema_id} before it is defined")
            channels.add(record.id)
        elif isinstance(record, Message):
            if record.channel_id not in channels:
                problems.append(f"a message on channel {record.channel_id} comes before its Channel record")
            if record.log_time < last_time.get(record.channel_id, record.log_time):
                problems.append(f"log time goes back on channel {record.channel_id} at {record.log_time}")
            last_time[record.channel_id] = record.log_time
            counts[record.channel_id] += 1
            times.append(record.log_time)
        elif isinstance(record, Statistics):
            statistics.append(record)
    if len(statistics) != 1:
        return [*problems, f"{len(statistics)} Statistics records (one expected)"]
    stats = statistics[0]
    if stats.message_count != sum(counts.values()) or dict(stats.channel_message_counts) != dict(counts):
        problems.append(f"Statistics count {stats.channel_message_counts}, the file holds {dict(counts)}")
    if times and (stats.message_start_time, stats.message_end_time) != (min(times), max(times)):
        problems.append("Statistics' message start and end times are not the messages' own")
    if stats.channel_count != len(channels) or stats.schema_count != len(schemas) - 1:
        problems.append("Statistics' channel or schema count is not the file's")
    return problems
