"""The tracking controller without ROS: what the tracking_controller node decides.

- `tracking`: TrackingCore (input checks, alignment, law, limits, monitor);
- `ending`: what it does when the reference ends;
- `monitor`: the bound monitor;
- `state_layout`: the layout of `tracking/state` rows; `state_row`: the row itself;
- `drops`: why an input is dropped, with the hint for each reason;
- `watchdog`: the controller's odometry watchdog;
- `status_gate`: when the status is recomputed and published;
- `status_keys`: the status's key names, and their parser.
"""
