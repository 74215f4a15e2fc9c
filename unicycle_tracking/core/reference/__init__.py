"""The reference robot (16): profiles of time, and their certified envelope.

- `profile`: ReferenceSample and the Profile interface;
- `envelope`: Envelope, and its certified bounds of a twist over [0, duration];
- `constant`: ConstantTwist (lines and circles), `figure_eight`: FigureEight, exact;
- `terms`: TermsProfile, sums of sinusoids and rationals, positions by quadrature;
- `spline`: TrajectoryFile, time-stamped samples interpolated by quintic splines;
- `alignment`: reference samples aligned with odometry stamps.
"""
