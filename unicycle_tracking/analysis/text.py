"""Numbers in the text tables for people: one convention for what is missing or not finite.

A value that does not exist (None) is MISSING ('-'); a non-finite one is written as Python
writes it ('inf', '-inf', 'nan'), with its unit; a time never reached is 'never'.
"""

from __future__ import annotations

__all__ = ['MISSING', 'num', 'verdict', 'when']

MISSING = '-'


def num(value: float | None, fmt: str = '.3f', unit: str = '') -> str:
    """Return value in `fmt` (a format spec), with ` unit` if given; MISSING for None."""
    if value is None:
        return MISSING
    return f'{value:{fmt}}' + (f' {unit}' if unit else '')


def verdict(ok: bool | None) -> str:
    """Return 'yes' or 'NO' for a check's outcome; MISSING for None."""
    return MISSING if ok is None else ('yes' if ok else 'NO')


def when(value: float | None, digits: int = 2, unit: str = 's') -> str:
    """Return the time `value` (in `unit`, with `digits` decimals), or 'never' for None."""
    return 'never' if value is None else f'{value:.{digits}f} {unit}'.rstrip()
