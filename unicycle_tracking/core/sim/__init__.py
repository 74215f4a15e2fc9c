"""Closed loops without ROS, and the realistic base.

- `pure`: the pure simulator, sampled-data and continuous time;
- `batch`: the sampled loop vectorised over N starts;
- `on_base`: the controller core driving the realistic base, in lockstep;
- `diffdrive`: the differential-drive base model;
- `base_commands`: the base's command checks and hold-until-timeout.
"""
