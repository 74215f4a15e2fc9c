"""Trajectories at run time: what the reference generator plays and decides.

- `timeline`: validation, time parameterisation, the generator's timeline;
- `splice`: a new trajectory blended onto the current reference;
- `retime`: the speed floor, time scaling to the limits, paths;
- `goals`: each received trajectory as a goal, with its outcome;
- `files`: the trajectory files `send` takes;
- `redelivery`: re-delivered trajectories recognised.
"""
