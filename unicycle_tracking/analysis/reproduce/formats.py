"""How the reproduction writes numbers in claims and the report: None as `never` or `-`."""

from __future__ import annotations

__all__ = ['fmt', 'num']


def fmt(value: float | None, digits: int = 2, unit: str = 's') -> str:
    """Return a time (or another quantity in `unit`), or `never` for None."""
    return 'never' if value is None else f'{value:.{digits}f} {unit}'.rstrip()


def num(value: float | None, digits: int = 3) -> str:
    """Return a number without its unit, or `-` for None."""
    return '-' if value is None else f'{value:.{digits}f}'

