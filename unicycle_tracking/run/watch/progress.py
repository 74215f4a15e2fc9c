"""Following the run: progress until its duration, or a bring-up's session until its limit.

In a bring-up (RunPlan.bringup: trajectory.initial none) `follow` has no end of its own:
`follow_session` prints the generator's trajectory statuses from /diagnostics as they come
and returns only at the session limit (run --duration); Ctrl-C, SIGTERM or a node that exits
end it through `check`, as in any run. In lockstep, `follow` is also the progress watchdog
(stall.py): a stall raises RunError naming the node that did not answer.
"""

from __future__ import annotations

import math
import sys
import time
from typing import IO, Callable, Sequence

from ..plan import RunError
from .cmd_vel import CmdVelCheck
from .node import READY_TIMEOUT
from .stall import StallWatch

__all__ = ['Progress', 'stepping_summary']


def stepping_summary(stamps: Sequence[int], times: Sequence[float]) -> str:
    """Describe how fast lockstep stepped: steps/s overall and in its first and last quarter.

    `stamps` are the new /clock stamps in order and `times` the steady times they arrived.
    The quarters are of the steps (by count), so a slow start shows as a first quarter
    below the rest; bring-up before the first step is not in it.
    """
    steps = len(stamps)
    if steps < 8:
        return f'{steps} steps'

    def rate(first: int, last: int) -> float:
        wall = times[last] - times[first]
        return (last - first) / wall if wall > 0 else math.inf

    quarter = steps // 4
    return (f'{steps} steps in {times[-1] - times[0]:.2f} s of stepping '
            f'({rate(0, steps - 1):.0f} steps/s; first quarter {rate(0, quarter):.0f}, '
            f'last quarter {rate(steps - 1 - quarter, steps - 1):.0f})')


class Progress(StallWatch, CmdVelCheck):
    """The watcher's progress display and its end of the run."""

    def follow(self, check: Callable[[], None], out: IO[str]) -> None:
        """Show progress until the run's duration has passed.

        Lockstep: sim time from /clock. Realtime: the reference's time since its first sample;
        if no reference comes, wall time after a grace of READY_TIMEOUT. A bring-up: see
        follow_session.
        """
        if self.plan.bringup:
            self.follow_session(check, out)
            return
        duration = self.plan.duration
        start = time.monotonic()
        bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=duration, unit='s', unit_scale=False,
                       desc='reference time' if self.plan.realtime else 'sim time',
                       bar_format='{desc}: {n:.2f}/{total:.2f} s |{bar}| {postfix}')
        marks = [0.25, 0.5, 0.75]
        last = 0.0
        while True:
            check()
            self.spin(0.1)
            now = time.monotonic()
            wall = now - start
            if now - self.cmd_checked >= 1.0:
                self.cmd_checked = now
                self.check_cmd_vel(out)
            if not self.plan.realtime:
                if self.advanced_at is None and wall > READY_TIMEOUT:
                    raise RunError(f'kinematic_plant published no step within '
                                   f'{READY_TIMEOUT:g} s (it waits until the controller, the '
                                   'reference generator and the recorder are matched)')
                if self.advanced_at is not None and now - self.advanced_at > \
                        self.stall_timeout and self.sim_time < duration - 1e-9:
                    raise RunError(self.stall_reason())
                t = self.sim_time
            elif self.reference_start is not None or wall > READY_TIMEOUT:
                t = self.reference_time if self.reference_start is not None else wall
            else:
                t = 0.0
            if bar is not None:
                bar.update(max(0.0, min(t, duration) - last))
                bar.set_postfix_str(f'real-time factor {t / wall:.1f}' if wall > 0 else '')
            elif marks and t >= marks[0] * duration:
                print(f'  t = {t:.2f} s of {duration:g} s (real-time factor '
                      f'{t / wall:.1f})', file=out, flush=True)
                marks.pop(0)
            last = max(last, min(t, duration))
            if t >= duration - 1e-9:
                break
            if self.reference_start is not None and time.monotonic() - self.reference_seen > 1.0:
                break  # realtime: the reference has ended (its last sample is just before)
        if bar is not None:
            bar.close()
        self.check_cmd_vel(out)
        # Let the last command and the last messages reach the recorder.
        self.spin(0.3)
        line = f'  done: t = {duration:g} s in {time.monotonic() - start:.2f} s wall'
        if not self.plan.realtime:
            line += f'; {stepping_summary(self.step_stamps, self.step_times)}'
        print(line, file=out, flush=True)

    def follow_session(self, check: Callable[[], None], out: IO[str]) -> None:
        """Follow a bring-up: print each trajectory status until the session limit, if any.

        Whatever the trajectories do (end, an empty one, a pause between them), the session
        goes on: only `check` (Ctrl-C, SIGTERM, a node that exits) or plan.session_limit
        (--duration: seconds since the controller became active) end it.
        """
        limit = self.plan.session_limit
        start = time.monotonic()
        print(f'bring-up: the controller is active; send trajectories to reference_trajectory or '
              f'reference_trajectory/path (unicycle-tracking send FILE, with ROS_DOMAIN_ID='
              f"{self.plan.env['ROS_DOMAIN_ID']}); "
              + ('Ctrl-C ends the session' if limit is None
                 else f'the session ends after {limit:g} s (or at Ctrl-C)'), file=out, flush=True)
        while True:
            check()
            self.spin(0.1)
            now = time.monotonic()
            while self.trajectory_news:
                print(f'  [{now - start:7.1f} s] {self.trajectory_news.pop(0)}', file=out,
                      flush=True)
            if now - self.cmd_checked >= 1.0:
                self.cmd_checked = now
                self.check_cmd_vel(out)
            if limit is not None and now - start >= limit:
                break
        self.check_cmd_vel(out)
        self.spin(0.3)  # the last command and messages reach the recorder
        print(f'  done: the session lasted {time.monotonic() - start:.1f} s (--duration '
              f'{limit:g} s)', file=out, flush=True)
