"""When things went wrong in a recorded run: gaps, drops and warnings, in time order.

`inspect --timeline` (and its JSON's `timeline`) lists, on the bag's time axis (s from its
first message, by receipt (log) time):
- gap: a periodic topic (median interval at most PERIODIC_MAX s) silent for longer than
  GAP_FACTOR times its median interval and at least GAP_MIN s (a stalled publisher, a
  stopped recorder, lost messages), also from its last message to the bag's end;
- drop: a rise of one of the controller's `dropped_<topic>:<reason>` counts on /diagnostics
  (the reason is in `detail`);
- repeat: a rise of the controller's `resent` count: exact repeats of the last odometry
  (same stamp, same pose), answered again rather than dropped;
- warning: a /diagnostics status turning WARN or ERROR (its task in `topic`, message in
  `detail`), e.g. a second publisher on cmd_vel.
Each event is {kind, t, length (gaps), topic, detail}. The chaos soak matches its fault
windows against this list.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
import statistics
from typing import Any

__all__ = ['GAP_FACTOR', 'GAP_MIN', 'format_timeline', 'timeline']

GAP_FACTOR = 3.0
GAP_MIN = 0.05  # s
PERIODIC_MAX = 0.5  # s: a topic whose median interval is longer is not periodic (no gaps)
DIAGNOSTICS = '/diagnostics'


def _status_task(name: str) -> str:
    return name.partition(': ')[2] or name


def timeline(bag: str | Path) -> dict[str, Any]:
    """Return the bag's timeline: {start_ns, events: [...]} (see the module's docstring)."""
    from rosbags.highlevel import AnyReader

    times: dict[str, list[int]] = defaultdict(list)
    events: list[dict[str, Any]] = []
    counts: dict[str, int] = {}
    levels: dict[str, int] = {}
    with AnyReader([Path(bag)]) as reader:
        start, end = reader.start_time, reader.end_time
        diag = [c for c in reader.connections if c.topic == DIAGNOSTICS]
        for conn, stamp, raw in reader.messages():
            times[conn.topic].append(stamp)
            if conn.topic != DIAGNOSTICS or conn not in diag:
                continue
            try:
                msg: Any = reader.deserialize(raw, conn.msgtype)
            except Exception:  # a damaged message: the rest of the timeline still holds
                continue
            t = (stamp - start) / 1e9
            for status in msg.status:
                name = str(status.name)
                level = int(status.level[0] if isinstance(status.level, bytes) else status.level)
                if level >= 1 and levels.get(name, 0) < 1:
                    events.append({'kind': 'warning', 't': round(t, 3),
                                   'topic': _status_task(name), 'detail': str(status.message)})
                levels[name] = level
                for kv in status.values:
                    key = str(kv.key)
                    if not (key.startswith('dropped_') or key == 'resent') \
                            or not str(kv.value).isdigit():
                        continue
                    value = int(kv.value)
                    before = counts.get(f'{name}|{key}', 0)
                    if value > before and key == 'resent':
                        events.append({'kind': 'repeat', 't': round(t, 3), 'topic': 'odom',
                                       'detail': 'exact repeats answered again '
                                                 f'x{value - before}'})
                    elif value > before:
                        topic, _, reason = key[len('dropped_'):].partition(':')
                        events.append({'kind': 'drop', 't': round(t, 3), 'topic': topic,
                                       'detail': f'{reason} x{value - before}'})
                    counts[f'{name}|{key}'] = value
    for topic, stamps in times.items():
        if len(stamps) < 10 or topic == DIAGNOSTICS:
            continue
        stamps.sort()
        intervals = [b - a for a, b in zip(stamps, stamps[1:])]
        median = statistics.median(intervals)
        if median > PERIODIC_MAX * 1e9:
            continue
        threshold = max(GAP_FACTOR * median, GAP_MIN * 1e9)
        for a, gap in zip(stamps, intervals):
            if gap > threshold:
                events.append({'kind': 'gap', 't': round((a - start) / 1e9, 3),
                               'length': round(gap / 1e9, 3), 'topic': topic,
                               'detail': f'{gap / 1e9:.3f} s silent (median '
                                         f'{median / 1e9 * 1e3:.1f} ms)'})
        tail = end - stamps[-1]
        if tail > threshold:  # silent from its last message to the bag's end
            events.append({'kind': 'gap', 't': round((stamps[-1] - start) / 1e9, 3),
                           'length': round(tail / 1e9, 3), 'topic': topic,
                           'detail': f'{tail / 1e9:.3f} s silent to the end of the bag'})
    events.sort(key=lambda e: (e['t'], e['kind']))
    return {'start_ns': start, 'events': events}


def format_timeline(data: dict[str, Any], limit: int = 200) -> str:
    """Return the timeline as text lines: t, kind, topic, detail (the first `limit` events)."""
    events = data['events']
    lines = [f'timeline ({len(events)} events; s from the first message):']
    for e in events[:limit]:
        lines.append(f"  {e['t']:9.3f}  {e['kind']:<7} {e.get('topic', ''):<24} "
                     f"{e.get('detail', '')}")
    if len(events) > limit:
        lines.append(f'  ... {len(events) - limit} more (--json lists them all)')
    return '\n'.join(lines)
