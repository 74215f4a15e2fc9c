"""Offline studies: metrics, the region of attraction, comparing and tuning laws.

- `metrics`: tracking metrics of a run;
- `roa`: the region of attraction, measured;
- `comparison`: the laws compared on one scenario;
- `tune`: choosing gains on a grid;
- `paper`: what the paper prints, for comparison.
"""
