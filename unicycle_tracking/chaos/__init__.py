"""`unicycle-tracking chaos`: a soak of the realtime stack under random, seeded faults.

- `schedule`: the seeded plan of faults and run-time trajectories (ROS-free);
- `invariants`: the observer's judgement, written apart from the controller's code
  (ROS-free, so that it is tested on hand-made streams);
- `proxy`: the fault proxy node between the base and the controller (odom, cmd_vel);
- `observer`: the independent observer node, which checks the invariants as the run goes
  and writes its own log;
- `soak`: the orchestration (processes, signals, the CPU hog, the foreign publisher) and
  the one-page report.
"""
