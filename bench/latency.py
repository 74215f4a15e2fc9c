"""4. Control latency: an odometry publish to the matching cmd_vel, through the real controller.

The pinger publishes Odometry (bytes) stamped t_k and times the TwistStamped stamped t_k that
comes back from tracking_controller (lockstep mode, the curvilinear scenario's gains, state
topics on: the node as it runs). Before each block of pings it publishes the reference and
accel samples of the block's stamps and lets them arrive, so a ping only waits for the law.
One ping is in flight at a time; the next goes out from the reply's callback.

The floor is a ping-pong with a node that does nothing: raw Odometry in, a constant Twist
(bytes) out, on the same executor loop (ros/runner.py), in the same process layout; a second
floor uses plain rclpy message objects (Odometry deserialised, a Twist object published).
Blocks of the three targets are interleaved, round after round, in the same run.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time
from typing import Any

from bench.common import (
    Proc, emit, executable, new_domain, percentile, ros_env, run_child,
    scenario_file, spread, wait_for)

TARGETS = ('node', 'floor_raw', 'floor_typed')
# Targets of issue 14: the node's p50 latency over the raw floor's, per layout.
RATIO_MAX = {'inproc': 1.5, 'processes': 1.25}
SCENARIO = 'curvilinear'
DT_NS = 10_000_000


# --- the child: the pinger (and, in one process, the responders) ---------------------------

def _child(args: argparse.Namespace) -> None:
    from geometry_msgs.msg import AccelStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from bench.rosnodes import LOCKSTEP_QOS, PongRaw, PongTyped, stamp_of
    from unicycle_tracking.core.params.scenario import load_scenario
    from unicycle_tracking.nodes.tracking_controller import TrackingController
    from unicycle_tracking.ros.cdr import OdometryCodec, TwistStampedCodec
    from unicycle_tracking.ros.runner import NodeStack, private_context

    pings, rounds, warm = args.pings, args.rounds, args.warm
    total = (pings + warm) * (rounds + 1)  # node stamps used
    sc = load_scenario(SCENARIO, duration=total * DT_NS * 1e-9 + 1.0)
    odom_codec = OdometryCodec('odom', 'base_link')
    ref_codec = OdometryCodec('odom', 'reference')
    accel_codec = TwistStampedCodec('reference')

    def sample(k: int) -> tuple[bytes, bytes, bytes]:
        ref = sc.profile.sample(k * DT_NS * 1e-9)
        half = 0.5 * ref.theta
        # The robot 5 cm off the reference, heading 0.05 rad off: a normal tracking step.
        oh = 0.5 * (ref.theta + 0.05)
        return (odom_codec.encode(k * DT_NS, ref.x + 0.05, ref.y - 0.03, math.sin(oh),
                                  math.cos(oh), ref.v, ref.omega),
                ref_codec.encode(k * DT_NS, ref.x, ref.y, math.sin(half), math.cos(half),
                                 ref.v, ref.omega),
                accel_codec.encode(k * DT_NS, ref.dv, ref.domega))

    class Pinger(Node):
        def __init__(self, samples: list[tuple[bytes, bytes, bytes]], **kwargs: Any) -> None:
            super().__init__('bench_pinger', **kwargs)
            self.samples = samples
            q = LOCKSTEP_QOS
            self.ref_pub = self.create_publisher(Odometry, 'reference', q)
            self.accel_pub = self.create_publisher(AccelStamped, 'reference/accel', q)
            self.pubs = {'node': self.create_publisher(Odometry, 'odom', q),
                         'floor_raw': self.create_publisher(Odometry, 'bench/ping', q),
                         'floor_typed': self.create_publisher(Odometry, 'bench/ping_typed', q)}
            self.subs = [
                self.create_subscription(TwistStamped, 'cmd_vel', self._on_cmd, q, raw=True),
                self.create_subscription(Twist, 'bench/pong', self._on_pong, q, raw=True),
                self.create_subscription(Twist, 'bench/pong_typed', self._on_pong, q,
                                         raw=True)]
            self.k = 0          # the next node stamp (index of samples)
            self.horizon = 0    # reference samples published up to here (exclusive)
            self.target = ''
            self.left = 0
            self.skip = 0
            self.sent_at = 0.0
            self.out: list[float] = []
            self.lost = 0

        def ready(self) -> bool:
            return all(p.get_subscription_count() >= 1 for p in (
                self.ref_pub, self.accel_pub, *self.pubs.values())) \
                and all(s.get_publisher_count() >= 1 for s in self.subs)

        def start(self, target: str, count: int, skip: int, out: list[float]) -> None:
            self.target, self.left, self.skip, self.out = target, count + skip, skip, out
            self._send()

        def _send(self) -> None:
            data = self.samples[self.k][0]
            self.sent_at = time.perf_counter()
            self.pubs[self.target].publish(data)

        def _done_one(self) -> None:
            elapsed = time.perf_counter() - self.sent_at
            if self.skip > 0:
                self.skip -= 1
            else:
                self.out.append(elapsed)
            if self.target == 'node':
                self.k += 1
            self.left -= 1
            if self.left > 0:
                self._send()

        def _on_cmd(self, data: bytes) -> None:
            if self.target == 'node' and self.left > 0 and stamp_of(data) == self.k * DT_NS:
                self._done_one()

        def _on_pong(self, data: bytes) -> None:
            if self.target != 'node' and self.left > 0:
                self._done_one()

        def resend(self) -> None:
            self.lost += 1
            self._send()

    with private_context() as ctx:
        pinger = Pinger([sample(k) for k in range(total + 1)], context=ctx)
        nodes: list[Any] = [pinger]
        if args.layout == 'inproc':
            cli = ['--ros-args', '--params-file', str(scenario_file(SCENARIO)),
                   '-p', f'duration:={total * DT_NS * 1e-9 + 1.0}', '-p', 'autostart:=true']
            nodes += [TrackingController(context=ctx, cli_args=cli), PongRaw(context=ctx),
                      PongTyped(context=ctx)]
        stack = NodeStack(ctx, nodes)

        def publish_references(upto: int) -> None:
            # In small groups: the controller keeps at most 64 half-received samples
            # (core.controller.tracking), and DDS may deliver a burst of one topic before the
            # other's.
            for k in range(pinger.horizon, upto):
                _, ref, accel = pinger.samples[k]
                pinger.ref_pub.publish(ref)
                pinger.accel_pub.publish(accel)
                if k % 16 == 15:
                    stack.spin_for(0.004)
            pinger.horizon = upto
            stack.spin_for(0.15)

        try:
            if not stack.spin_until(pinger.ready, timeout=30.0):
                raise SystemExit('latency: the responders never matched')
            stack.spin_for(0.5)
            per_round: dict[str, list[list[float]]] = {t: [] for t in TARGETS}
            for r in range(rounds + 1):  # round 0 warms up and is not counted
                order = TARGETS[r % 3:] + TARGETS[:r % 3]
                for target in order:
                    if target == 'node' and pinger.k + pings + warm > pinger.horizon:
                        # The controller's ReferenceBuffer holds 512 samples.
                        publish_references(min(pinger.k + 480, total + 1))
                    out: list[float] = []
                    pinger.start(target, pings, warm, out)
                    if not stack.spin_until(lambda: pinger.left == 0, timeout=5.0):
                        pinger.resend()
                        if not stack.spin_until(lambda: pinger.left == 0, timeout=10.0):
                            raise SystemExit(f'latency: {target} stopped answering')
                    if r > 0:
                        per_round[target].append(out)
        finally:
            stack.close()
    result: dict[str, Any] = {'layout': args.layout, 'pings_per_round': pings,
                              'rounds': rounds, 'warm_up_per_round': warm, 'lost': pinger.lost}
    groups = 5
    for target in TARGETS:
        rounds_us = [[1e6 * x for x in block] for block in per_round[target]]
        flat = [x for block in rounds_us for x in block]
        size = max(1, len(rounds_us) // groups)
        grouped = [[x for block in rounds_us[i:i + size] for x in block]
                   for i in range(0, size * groups, size)]
        result[target] = {
            'p50_us': percentile(flat, 50), 'p90_us': percentile(flat, 90),
            'p99_us': percentile(flat, 99), 'max_us': max(flat), 'samples': len(flat),
            'group_p50_us': [percentile(g, 50) for g in grouped if g]}
    result['group_ratio_p50'] = [
        n / f for n, f in zip(result['node']['group_p50_us'], result['floor_raw']['group_p50_us'])]
    emit(result)


# --- the driver ---------------------------------------------------------------------------

def pipe_round_trip(cpu_a: int | None, cpu_b: int | None, count: int = 3000) -> dict[str, float]:
    """Time a one-byte ping-pong over two pipes between two processes: the OS's floor.

    cpu_a and cpu_b pin the two ends (None: the scheduler decides). On a VM a wake-up
    across vCPUs goes through the hypervisor; on one vCPU it is a context switch.
    """
    import os

    r1, w1 = os.pipe()
    r2, w2 = os.pipe()
    pid = os.fork()
    if pid == 0:  # the echo
        try:
            if cpu_b is not None:
                os.sched_setaffinity(0, {cpu_b})
            for _ in range(count):
                os.read(r1, 1)
                os.write(w2, b'x')
        finally:
            os._exit(0)
    before = os.sched_getaffinity(0)
    if cpu_a is not None:
        os.sched_setaffinity(0, {cpu_a})
    times = []
    try:
        for _ in range(count):
            t0 = time.perf_counter()
            os.write(w1, b'x')
            os.read(r2, 1)
            times.append(time.perf_counter() - t0)
    finally:
        os.waitpid(pid, 0)
        os.sched_setaffinity(0, before)
        for fd in (r1, w1, r2, w2):
            os.close(fd)
    return {'p50_us': 1e6 * percentile(times, 50), 'p99_us': 1e6 * percentile(times, 99)}


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Run the latency measurement in one process and across processes; return the figures."""
    pings, rounds = (100, 10) if quick else (100, 50)
    common = ['--pings', str(pings), '--rounds', str(rounds)]
    out: dict[str, Any] = {'scenario': SCENARIO, 'pings_per_round': pings, 'rounds': rounds}
    import os

    cores = sorted(os.sched_getaffinity(0))
    out['os_pipe_round_trip'] = {'unpinned': pipe_round_trip(None, None)}
    if len(cores) >= 2:
        out['os_pipe_round_trip']['same_core'] = pipe_round_trip(cores[0], cores[0])
        out['os_pipe_round_trip']['two_cores'] = pipe_round_trip(cores[0], cores[1])
    domain = new_domain()
    out['inproc'] = run_child('latency', ['--layout', 'inproc', *common],
                              env=ros_env(domain), log=work / 'latency-inproc.log',
                              timeout=120.0)
    domain = new_domain()
    env = ros_env(domain)
    params = ['--ros-args', '--params-file', str(scenario_file(SCENARIO)), '-p',
              'duration:=1000.0', '-p', 'autostart:=true']
    procs = [
        Proc([str(executable('tracking_controller')), *params], env,
             work / 'latency-controller.log'),
        Proc([sys.executable, '-m', 'bench.rosnodes', 'pong_raw'], env,
             work / 'latency-pong-raw.log'),
        Proc([sys.executable, '-m', 'bench.rosnodes', 'pong_typed'], env,
             work / 'latency-pong-typed.log'),
    ]
    try:
        wait_for(lambda: 'activated' in procs[0].text(), 30.0)
        cpu0 = [p.cpu_seconds() for p in procs]
        out['processes'] = run_child('latency', ['--layout', 'processes', *common],
                                     env=env, log=work / 'latency-pinger.log', timeout=180.0)
        cpu1 = [p.cpu_seconds() for p in procs]
    finally:
        for proc in procs:
            proc.stop()
    # CPU per answered ping (all threads of the responder; the reference samples the
    # controller also took are included: two messages per ping).
    answered = (rounds + 1) * (pings + 3)
    out['processes']['responder_cpu_us_per_ping'] = {
        name: 1e6 * (b - a) / answered
        for name, a, b in zip(('node', 'floor_raw', 'floor_typed'), cpu0, cpu1)}
    for layout in ('inproc', 'processes'):
        r = out[layout]
        r['ratio_p50'] = r['node']['p50_us'] / r['floor_raw']['p50_us']
        r['ratio_p99'] = r['node']['p99_us'] / r['floor_raw']['p99_us']
        r['ratio_p50_groups'] = spread(r['group_ratio_p50'])
        r['ratio_p50_typed_floor'] = r['node']['p50_us'] / r['floor_typed']['p50_us']
        r['added_p50_us'] = r['node']['p50_us'] - r['floor_raw']['p50_us']
    out['target'] = {'ratio_p50_max': dict(RATIO_MAX)}
    out['met'] = all(out[layout]['ratio_p50'] <= RATIO_MAX[layout]
                     for layout in ('inproc', 'processes'))
    return out


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    result = []
    pipe = res['os_pipe_round_trip']
    if 'two_cores' in pipe:
        result.append(('4. OS floor: pipe round trip between two processes, same core / two '
                       'cores / unpinned (p50)',
                       f'{pipe["same_core"]["p50_us"]:.0f} / {pipe["two_cores"]["p50_us"]:.0f} / '
                       f'{pipe["unpinned"]["p50_us"]:.0f} µs', 'evidence'))
    for layout, label in (('inproc', 'one process'), ('processes', 'across processes')):
        r = res[layout]
        result.append((
            f'4. odom → cmd_vel latency, {label}: node p50 / p99',
            f'{r["node"]["p50_us"]:.0f} / {r["node"]["p99_us"]:.0f} µs', ''))
        result.append((
            f'4. raw ping-pong floor, {label}: p50 / p99 (message objects: p50)',
            f'{r["floor_raw"]["p50_us"]:.0f} / {r["floor_raw"]["p99_us"]:.0f} µs '
            f'({r["floor_typed"]["p50_us"]:.0f} µs)', ''))
        limit = RATIO_MAX[layout]
        met = 'met' if r['ratio_p50'] <= limit else 'MISSED'
        if layout == 'processes':
            cpu = r['responder_cpu_us_per_ping']
            result.append((
                '4. responder CPU per ping across processes: node (incl. its reference '
                'samples) / raw floor / message objects',
                f'{cpu["node"]:.0f} / {cpu["floor_raw"]:.0f} / {cpu["floor_typed"]:.0f} µs',
                'evidence'))
        rr = r['ratio_p50_groups']
        result.append((
            f'4. node / floor at p50, {label} (range over 5 groups of rounds)',
            f'{r["ratio_p50"]:.2f} ({rr["min"]:.2f}–{rr["max"]:.2f})', f'≤ {limit:.2f}: {met}'))
    return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--layout', choices=('inproc', 'processes'), required=True)
    parser.add_argument('--pings', type=int, default=100)
    parser.add_argument('--rounds', type=int, default=30)
    parser.add_argument('--warm', type=int, default=3)
    _child(parser.parse_args())


if __name__ == '__main__':
    main()
