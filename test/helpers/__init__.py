"""Helpers of the tests, each written once; the fixtures are in test/conftest.py.

- `proc`: child processes that die with the test process, /proc look-ups, `wait_for`,
  the `unicycle-tracking` command.
- `runs`: `unicycle-tracking run` as a process (`RunProcess`), its output in a file.
- `ros`: launch-free ROS tests: scenario `--ros-args`, collecting subscriptions (rclpy).
- `messages`: yaw quaternions and rosbags message builders for written bags (no rclpy).
- `streams`: what a run's recorded streams must be (lockstep steps, realtime odometry).
- `sims`: shipped scenarios and their pure simulation, loaded once per process.
- `rosnames`: which module names belong to ROS (the import-blocking tests).

test/ is on sys.path (pytest's rootdir conftest, prepend import mode; `python test/x.py`
puts it there as the script's folder), so tests import them as `helpers.<module>`.
"""
