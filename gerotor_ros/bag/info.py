"""``gerotor bag info``: topics, counts, duration, stream description and gaps of a bag."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gerotor_ros.bag.errors import BagError
from gerotor_ros.bag.store import (
    BagContents,
    bag_parts,
    deserialize,
    frames_stamp_and_width,
    read_messages,
    typestore,
)
from gerotor_ros.core.monitoring.sequencer import BlockSequencer, Gap, Rejected
from gerotor_ros.core.stream import StreamInfo
from gerotor_ros.topics import FRAMES_TOPIC as FRAMES
from gerotor_ros.topics import INFO_TOPIC as INFO


def bag_info(path: Path) -> dict[str, Any]:
    """Return a summary of the bag at ``path`` (streams it once)."""
    store = typestore()
    contents = BagContents()
    # The nodes' sequencer, fed stamps and lengths only: the same gaps as the replay.
    sequencer = BlockSequencer()
    info: StreamInfo | None = None
    gaps: list[dict[str, float]] = []
    first: int | None = None
    frames = 0
    for msg in read_messages(path, contents=contents):
        if msg.topic == INFO:
            try:
                text = deserialize(msg, store).data
            except BagError as exc:
                contents.problems.append(f'daq/info unusable: {exc}')
                continue
            for event in sequencer.add_info_json(text):
                if isinstance(event, Rejected):
                    contents.problems.append(event.reason)
            info = info or sequencer.info
        elif msg.topic == FRAMES:
            try:
                stamp, width = frames_stamp_and_width(msg.data)
            except BagError as exc:
                contents.problems.append(str(exc))
                continue
            frames += 1
            first = stamp if first is None else first
            current = sequencer.info
            for event in sequencer.place(stamp, width):
                if isinstance(event, Gap) and current is not None:
                    at = sequencer.index_to_ns(event.index)
                    gaps.append(
                        {
                            'at_s': (at - first) * 1e-9,
                            'missing_s': event.missing / current.sample_rate_hz,
                            'missing_blocks': max(1, round(event.missing / width)),
                        }
                    )
    if not contents.topics:
        contents.problems.append('the bag holds no messages')
    return {
        'path': str(path),
        'parts': [str(p) for p in bag_parts(path)],
        'duration_s': contents.duration_s,
        'topics': {
            t: {'type': contents.topics[t], 'count': contents.counts[t]}
            for t in sorted(contents.topics)
        },
        'stream': json.loads(info.to_json()) if info is not None else None,
        'frames': frames,
        'gaps': gaps,
        'problems': contents.problems
        if info is not None or not frames
        else contents.problems
        + [f'{frames} frames but no {INFO}: the stream cannot be interpreted'],
    }


def format_info(summary: dict[str, Any]) -> str:
    """Return the human-readable text of :func:`bag_info`."""
    lines = [
        f'bag {summary["path"]} ({len(summary["parts"])} part(s)), {summary["duration_s"]:.2f} s'
    ]
    width = max((len(t) for t in summary['topics']), default=10)
    for topic, v in summary['topics'].items():
        lines.append(f'  {topic:<{width}}  {v["count"]:8d}  {v["type"]}')
    s = summary['stream']
    if s:
        chans = ', '.join(f'{c["name"]} [{c["unit"]}]' for c in s['channels'])
        lines.append(
            f'stream: {s["source"]}, {s["sample_rate_hz"]:g} Hz, '
            f'blocks of {s["block_size"]}, {chans}'
        )
        op = s.get('operating_point')
        if op:
            lines.append(f'  operating point: {json.dumps(op)}')
    lines.append(f'frames: {summary["frames"]}, gaps: {len(summary["gaps"])}')
    for g in summary['gaps']:
        lines.append(
            f'  gap at {g["at_s"]:.3f} s: {g["missing_s"] * 1e3:.1f} ms '
            f'({g["missing_blocks"]} block(s))'
        )
    for p in summary['problems']:
        lines.append(f'problem: {p}')
    return '\n'.join(lines)
