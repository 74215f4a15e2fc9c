"""What the paper prints for its scenarios: the bound numbers of Sec. 4, for comparison."""

from __future__ import annotations

__all__ = ['PRINTED_BOUNDS']

# Keys: s (51), e0 (54), mu0 (55), alpha_max, e_theta0; missing where the paper gives none.
PRINTED_BOUNDS: dict[str, dict[str, float]] = {
    'curvilinear': {'s': 2.12, 'e0': 1.71, 'mu0': 0.50, 'alpha_max': 0.66, 'e_theta0': 0.34},
    'straight_test1': {'s': 3.2, 'e0': 2.51, 'mu0': 0.80, 'e_theta0': 0.71},
    'straight_test2': {'s': 8.0, 'e0': 6.56, 'mu0': 0.98, 'e_theta0': 1.02},
}
