"""7. The recorder: the highest Odometry rate it records without a drop, and SIGKILL losses.

Rate: a publisher process sends nav_msgs/Odometry (bytes; stamp = sequence number) on one
topic per rate level, for a few seconds each with a pause between, reliable keep-last 1000
(the stack's lockstep QoS); the `recorder` executable records all of them, is stopped with
SIGINT, and the bag is read back: a level has zero drops when every sequence number is in
the bag. A level the publisher itself cannot sustain (under 97 % of the rate) is reported as
publisher-limited, not as the recorder's.

SIGKILL: one publisher streams Odometry at 1 kHz; our recorder and a recorder on rosbags'
own Writer (MCAP storage) record it side by side and are killed with SIGKILL at the same
moment, at a different phase in each repetition. Both bags are repaired
(unicycle_tracking.bag.repair) and the data lost is the time between the last message
published before the kill and the last one recovered.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import signal
import sys
import time
from typing import Any

from bench.common import (
    Proc, emit, executable, fmt, fmt_spread, new_domain, ros_env, spread, time_left, wait_for)

KILL_RATE = 1000.0


# --- children -----------------------------------------------------------------------------

def _publishers(node: Any, topics: list[str]) -> list[Any]:
    """Create an Odometry publisher per topic with the stack's lockstep QoS."""
    from nav_msgs.msg import Odometry

    from bench.rosnodes import LOCKSTEP_QOS

    return [node.create_publisher(Odometry, t, LOCKSTEP_QOS) for t in topics]


def _paced(pub: Any, codec: Any, rate: float, count: int, log: list[tuple[int, float]] | None
           ) -> tuple[int, float]:
    """Publish `count` messages at `rate`; return (sent, seconds)."""
    t0 = time.perf_counter()
    i = 0
    while i < count:
        due = min(count, int((time.perf_counter() - t0) * rate) + 1)
        if i >= due:
            time.sleep(0.0002)
            continue
        while i < due:
            pub.publish(codec.encode(i, float(i), 0.0, 0.0, 1.0, 0.0, 0.0))
            if log is not None and i % 50 == 0:
                log.append((i, time.monotonic()))
            i += 1
    return i, time.perf_counter() - t0


def _child_publish(args: argparse.Namespace) -> None:
    from unicycle_tracking.ros.runner import private_context
    from unicycle_tracking.ros.cdr import OdometryCodec

    import rclpy

    codec = OdometryCodec('odom', 'base_link')
    rates = [float(r) for r in args.rates.split(',')]
    topics = [f'{args.prefix}_{r:g}' for r in rates]
    with private_context() as ctx:
        node = rclpy.create_node('bench_publisher', context=ctx)
        pubs = _publishers(node, topics)
        if not wait_for(lambda: all(p.get_subscription_count() >= args.subs for p in pubs),
                        30.0):
            raise SystemExit('publisher: the recorder never subscribed')
        time.sleep(0.5)
        levels = []
        for rate, pub, topic in zip(rates, pubs, topics):
            sent, seconds = _paced(pub, codec, rate, int(rate * args.seconds), None)
            levels.append({'topic': topic, 'rate': rate, 'sent': sent,
                           'achieved_rate': sent / seconds})
            time.sleep(args.pause)
        node.destroy_node()
    emit({'levels': levels})


def _child_stream(args: argparse.Namespace) -> None:
    from unicycle_tracking.ros.runner import private_context
    from unicycle_tracking.ros.cdr import OdometryCodec

    import rclpy

    codec = OdometryCodec('odom', 'base_link')
    with private_context() as ctx:
        node = rclpy.create_node('bench_stream', context=ctx)
        (pub,) = _publishers(node, [args.topic])
        if not wait_for(lambda: pub.get_subscription_count() >= args.subs, 30.0):
            raise SystemExit('stream: the recorders never subscribed')
        time.sleep(0.5)
        print('streaming', file=sys.stderr, flush=True)
        schedule: list[tuple[int, float]] = []
        sent, seconds = _paced(pub, codec, args.rate, int(args.rate * args.seconds), schedule)
        node.destroy_node()
    emit({'sent': sent, 'seconds': seconds, 'schedule': schedule})


def _child_rosbags(args: argparse.Namespace) -> None:
    """Record one topic raw into a bag written by rosbags' own Writer (MCAP storage)."""
    from nav_msgs.msg import Odometry
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from bench.rosnodes import LOCKSTEP_QOS
    from unicycle_tracking.ros.runner import NodeStack, private_context

    import rclpy

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    writer = Writer(args.bag, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection(args.topic, 'nav_msgs/msg/Odometry',
                                 typestore=get_typestore(Stores.ROS2_JAZZY))
    with private_context() as ctx:
        node = rclpy.create_node('rosbags_recorder', context=ctx)
        clock = node.get_clock()

        def record(data: bytes) -> None:
            writer.write(conn, clock.now().nanoseconds, data)

        node.create_subscription(Odometry, args.topic, record, LOCKSTEP_QOS, raw=True)
        stack = NodeStack(ctx, [node])
        stack.spin_until(lambda: bool(stop), timeout=600.0)
        stack.close()
    writer.close()


def _child_count(args: argparse.Namespace) -> None:
    """Subscribe raw and keep only each sequence number: the floor of recording."""
    from nav_msgs.msg import Odometry

    from bench.rosnodes import LOCKSTEP_QOS, stamp_of
    from unicycle_tracking.ros.runner import NodeStack, private_context

    import rclpy

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    seen: dict[str, list[int]] = {t: [] for t in args.topics.split(',')}
    with private_context() as ctx:
        node = rclpy.create_node('bench_counter', context=ctx)
        for topic, sink in seen.items():
            node.create_subscription(Odometry, topic, lambda data, sink=sink: sink.append(
                stamp_of(data)), LOCKSTEP_QOS, raw=True)
        print('counting', file=sys.stderr, flush=True)
        stack = NodeStack(ctx, [node])
        stack.spin_until(lambda: bool(stop), timeout=600.0)
        stack.close()
    emit({'sequences': seen})


# --- reading bags ---------------------------------------------------------------------------

def _sequences(bag: Path) -> dict[str, list[int]]:
    """Return the sequence numbers (Odometry stamps) recorded per topic, from every .mcap."""
    from mcap.reader import make_reader

    from unicycle_tracking.ros.cdr import OdometryCodec

    out: dict[str, list[int]] = {}
    for file in sorted(bag.glob('*.mcap')):
        with file.open('rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages():
                out.setdefault(channel.topic, []).append(OdometryCodec.decode(message.data)[0])
    return out


# --- the driver -----------------------------------------------------------------------------

def _rate_ladder(rates: list[float], seconds: float, work: Path, subscriber: str
                 ) -> dict[str, Any]:
    """Publish the rate levels to `subscriber` ('recorder' or the bare 'counter')."""
    import subprocess

    from bench.common import ROOT, run_child

    env = ros_env(new_domain())
    prefix = '/bench/odom'
    topics = [f'{prefix}_{r:g}' for r in rates]
    bag = work / f'{subscriber}-rate-bag'
    log = work / f'{subscriber}-rate.log'
    out_path = work / f'{subscriber}-rate.json'
    if subscriber == 'recorder':
        argv = [str(executable('recorder')), '--ros-args', '-p', f'bag_path:={bag}',
                '-p', f'topics:={json.dumps(topics)}']
        ready = 'recording'
    else:
        argv = [sys.executable, '-m', 'bench.recording', 'count', '--topics', ','.join(topics)]
        ready = 'counting'
    with log.open('wb') as err, out_path.open('wb') as out:
        sub = subprocess.Popen(argv, stdout=out, stderr=err, env=env, cwd=ROOT,
                               start_new_session=True)
        try:
            wait_for(lambda: ready in log.read_text(errors='replace'), 30.0)
            pub = run_child('recording', ['publish', '--prefix', prefix,
                                          '--rates', ','.join(f'{r:g}' for r in rates),
                                          '--seconds', str(seconds), '--pause', '1.0'],
                            env=env, log=work / f'{subscriber}-rate-publisher.log',
                            timeout=60.0 + len(rates) * (seconds + 2.0))
            time.sleep(0.5)
        finally:
            if sub.poll() is None:
                sub.send_signal(signal.SIGINT)
            try:
                sub.wait(timeout=20.0)
            except subprocess.TimeoutExpired:
                sub.kill()
                sub.wait()
    if subscriber == 'recorder':
        seqs = _sequences(bag)
    else:
        seqs = json.loads(out_path.read_text().strip().splitlines()[-1])['sequences']
    levels = []
    for level in pub['levels']:
        got = set(seqs.get(level['topic'], []))
        unique = len(got)
        level['received'] = unique
        level['dropped'] = level['sent'] - unique
        # Drops in one run of consecutive numbers are one stall, not a steady overload.
        missing = sorted(set(range(level['sent'])) - got)
        runs = 0
        longest = 0
        length = 0
        for i, k in enumerate(missing):
            if i == 0 or k != missing[i - 1] + 1:
                runs += 1
                length = 0
            length += 1
            longest = max(longest, length)
        level['drop_runs'] = runs
        level['longest_gap_ms'] = 1e3 * longest / level['rate']
        level['publisher_limited'] = level['achieved_rate'] < 0.97 * level['rate']
        levels.append(level)
    # Sustained: this level and every lower one without a drop (levels go up).
    sustained = 0.0
    for lv in levels:
        if lv['dropped'] > 0 or lv['publisher_limited']:
            break
        sustained = lv['rate']
    first_drop = next((lv['rate'] for lv in levels if lv['dropped'] > 0), None)
    return {'subscriber': subscriber, 'levels': levels, 'seconds_per_level': seconds,
            'max_zero_drop_rate': sustained,
            'highest_level_without_drops': max(
                (lv['rate'] for lv in levels
                 if lv['dropped'] == 0 and not lv['publisher_limited']), default=0.0),
            'first_rate_with_drops': first_drop,
            'publisher_limit': max(lv['achieved_rate'] for lv in levels)}


def _kill_once(seconds: float, kill_after: float, work: Path, tag: str) -> dict[str, Any]:
    from bench.common import ROOT
    from unicycle_tracking.bag.repair import repair_bag

    env = ros_env(new_domain())
    topic = '/bench/stream'
    ours_bag, theirs_bag = work / f'{tag}-ours', work / f'{tag}-rosbags'
    ours = Proc([str(executable('recorder')), '--ros-args', '-p', f'bag_path:={ours_bag}',
                 '-p', f'topics:={json.dumps([topic])}'], env, work / f'{tag}-ours.log')
    theirs = Proc([sys.executable, '-m', 'bench.recording', 'rosbags-recorder', '--bag',
                   str(theirs_bag), '--topic', topic], env, work / f'{tag}-rosbags.log')
    stream_log = work / f'{tag}-stream.log'
    out_path = work / f'{tag}-stream.json'
    with stream_log.open('wb') as err, out_path.open('wb') as out:
        import subprocess

        stream = subprocess.Popen(
            [sys.executable, '-m', 'bench.recording', 'stream', '--topic', topic, '--rate',
             str(KILL_RATE), '--seconds', str(seconds), '--subs', '2'],
            stdout=out, stderr=err, env=env, cwd=ROOT, start_new_session=True)
        try:
            if not wait_for(lambda: 'streaming' in stream_log.read_text(errors='replace'), 40.0):
                raise RuntimeError(f'stream did not start; see {stream_log}')
            time.sleep(kill_after)
            t_kill = time.monotonic()
            ours.kill()
            theirs.kill()
            stream.wait(timeout=seconds + 30.0)
        finally:
            if stream.poll() is None:
                stream.kill()
                stream.wait()
    result = json.loads(out_path.read_text().strip().splitlines()[-1])
    schedule = result['schedule']
    # The last message published before the kill (the schedule has one entry per 50).
    before = [(i, t) for i, t in schedule if t <= t_kill]
    i0, ti = before[-1] if before else (0, t_kill)
    published = i0 + int((t_kill - ti) * KILL_RATE)
    figures: dict[str, Any] = {'published_before_kill': published + 1,
                               'kill_after_s': kill_after}
    for name, bag in (('ours', ours_bag), ('rosbags', theirs_bag)):
        report = repair_bag(bag)
        seqs = [i for values in _sequences(bag).values() for i in values]
        last = max(seqs, default=-1)
        figures[name] = {
            'recovered': len(set(seqs)), 'last_recovered': last,
            'lost_messages': max(0, published + 1 - len(set(seqs))),
            'lost_s': max(0.0, (published - last) / KILL_RATE),
            'bytes_discarded': report.bytes_discarded}
    return figures


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Measure the rate ladder and the SIGKILL losses; return the figures."""
    if quick:
        rates, seconds, kills = [20000.0, 30000.0], 1.0, [1.9]
    else:
        rates, seconds, kills = [5000.0, 10000.0, 15000.0, 20000.0, 25000.0, 30000.0,
                                 40000.0], 2.0, [2.3, 2.75, 3.2]
    out: dict[str, Any] = {'message': 'nav_msgs/msg/Odometry (frame ids odom, base_link)',
                           'qos': 'reliable, keep-last 1000'}
    out['rate'] = _rate_ladder(rates, seconds, work, 'recorder')
    if not quick and time_left() > 90.0:
        # The same ladder into raw subscriptions that do nothing: rclpy's and DDS's ceiling.
        out['rate_floor'] = _rate_ladder(rates, seconds, work, 'counter')
    runs = [_kill_once(kill_after + 2.0, kill_after, work, f'recorder-kill-{i}')
            for i, kill_after in enumerate(kills)]
    out['sigkill'] = {'rate_hz': KILL_RATE, 'runs': runs,
                      'ours_lost_s': spread(r['ours']['lost_s'] for r in runs),
                      'rosbags_lost_s': spread(r['rosbags']['lost_s'] for r in runs)}
    out['target'] = {'zero_drop_rate_min': 20000, 'sigkill_lost_s_max': 1.0}
    out['met'] = {'rate': out['rate']['max_zero_drop_rate'] >= 20000,
                  'sigkill': out['sigkill']['ours_lost_s']['max'] <= 1.0}
    return out


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    rate = res['rate']
    def ladder(levels: list[dict[str, Any]]) -> str:
        return ', '.join(
            f'{fmt(lv["rate"])}: {lv["dropped"]}'
            + (f' in {lv["drop_runs"]} gaps ≤ {lv["longest_gap_ms"]:.0f} ms'
               if lv['dropped'] else '')
            + (' (publisher-limited)' if lv['publisher_limited'] else '')
            for lv in levels)

    ok = rate['max_zero_drop_rate'] >= 20000
    kill = res['sigkill']
    result = [
        ('7. recorder: highest Odometry rate with zero drops at it and below (publisher in '
         'another process)',
         f'{fmt(rate["max_zero_drop_rate"])} msg/s', f'≥ 20k: {"met" if ok else "MISSED"}'),
        ('7. recorder: drops per level (msg/s: dropped)', ladder(rate['levels']), '')]
    floor = res.get('rate_floor')
    if floor is not None:
        result.append((
            '7. floor: raw subscription that only counts, drops per level',
            ladder(floor['levels']),
            'evidence'))
    return result + [
        (f'7. SIGKILL at {fmt(kill["rate_hz"])} msg/s: data lost, ours / rosbags Writer '
         '(both repaired)',
         f'{fmt_spread(kill["ours_lost_s"], 2, "s")} / '
         f'{fmt_spread(kill["rosbags_lost_s"], 2, "s")}',
         f'≤ 1 s: {"met" if kill["ours_lost_s"]["max"] <= 1.0 else "MISSED"}'),
    ]


def main() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest='command', required=True)
    p = sub.add_parser('publish')
    p.add_argument('--prefix', required=True)
    p.add_argument('--rates', required=True)
    p.add_argument('--seconds', type=float, default=3.0)
    p.add_argument('--pause', type=float, default=1.0)
    p.add_argument('--subs', type=int, default=1)
    s = sub.add_parser('stream')
    s.add_argument('--topic', required=True)
    s.add_argument('--rate', type=float, default=KILL_RATE)
    s.add_argument('--seconds', type=float, default=6.0)
    s.add_argument('--subs', type=int, default=1)
    c = sub.add_parser('count')
    c.add_argument('--topics', required=True)
    r = sub.add_parser('rosbags-recorder')
    r.add_argument('--bag', type=Path, required=True)
    r.add_argument('--topic', required=True)
    args = parser.parse_args()
    {'publish': _child_publish, 'stream': _child_stream,
     'rosbags-recorder': _child_rosbags, 'count': _child_count}[args.command](args)


if __name__ == '__main__':
    main()
