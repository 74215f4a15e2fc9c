"""Which received trajectories are re-deliveries, and the answers they get again.

A volatile reader that matches a writer late never gets what the writer published before,
so a sender that got no answer publishes the same trajectory again (`unicycle-tracking
send` does every 2 s). The reference generator takes bytes equal to a copy received less
than `window` seconds before (goal_key, core.trajectory.goals, names the bytes) as a re-delivery:
no new goal, and the answer the first copy got, once more. Each table keeps the newest `keep`
entries. Times are steady-clock seconds.
"""

from __future__ import annotations

from typing import Generic, TypeVar

__all__ = ['Redeliveries']

A = TypeVar('A')


class Redeliveries(Generic[A]):
    """The copies received (goal_key: time of the last one) and the answers given."""

    def __init__(self, window: float, keep: int) -> None:
        self.window = window
        self.keep = keep
        self._copies: dict[str, float] = {}
        self._answers: dict[str, A] = {}
        self._keys: dict[int, str] = {}  # goal id: goal_key of its bytes

    def repeat_of(self, key: str, now: float) -> float | None:
        """Note a copy of `key` received at `now`.

        Return the seconds since the last copy when it is a re-delivery, else None.
        """
        last = self._copies.get(key)
        self._copies[key] = now
        if last is not None and now - last < self.window:
            return now - last
        for table in (self._copies, self._answers):
            while len(table) > self.keep:
                del table[next(iter(table))]
        return None

    def begin(self, goal_id: int, key: str) -> None:
        """Note that goal goal_id was made from the bytes named `key`."""
        self._keys[goal_id] = key
        while len(self._keys) > self.keep:
            del self._keys[next(iter(self._keys))]

    def key(self, goal_id: int) -> str:
        """Return the goal_key of goal goal_id ('' when unknown or forgotten)."""
        return self._keys.get(goal_id, '')

    def answered(self, goal_id: int, answer: A) -> None:
        """Keep the answer of goal goal_id for its re-delivered copies."""
        key = self._keys.get(goal_id)
        if key is not None:
            self._answers[key] = answer

    def answer(self, key: str) -> A | None:
        """Return the answer the bytes named `key` got, if any is kept."""
        return self._answers.get(key)
