"""A latched staleness watchdog on an injected clock (shared by the Go2 and NERO links)."""

from __future__ import annotations

import math

__all__ = ["TIME_EPS_S", "Watchdog", "next_deadline"]

#: Tolerance on time comparisons [s]: ages computed from float timestamps (e.g.
#: 100.05 - 100.0 = 0.04999999999999716) count as reaching the limit within 1 ns.
TIME_EPS_S = 1e-9


class Watchdog:
    """Trips when the last valid input is ``timeout_s`` old or older, and stays tripped.

    The watchdog holds no clock: every call passes ``now_s`` and the time of the last
    valid input, both on the same monotonic clock [s]. Before any valid input the
    reference is ``start_s`` (the link's creation), so a peer that never answers trips
    it too. Once tripped (``latched``), only :meth:`rearm` with fresh input clears it.
    "Old or older" holds to within :data:`TIME_EPS_S`.

    Args:
        timeout_s: staleness limit [s], > 0.
        start_s: reference time before the first valid input [s].
    """

    __slots__ = ("_latched", "_start_s", "timeout_s", "trips")

    def __init__(self, timeout_s: float, start_s: float) -> None:
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"Watchdog: timeout_s={timeout_s} must be finite and > 0")
        self.timeout_s = float(timeout_s)
        self._start_s = float(start_s)
        self._latched = False
        #: Number of times the watchdog tripped.
        self.trips = 0

    @property
    def latched(self) -> bool:
        """True from a trip until a successful :meth:`rearm`."""
        return self._latched

    def age(self, now_s: float, last_valid_s: float | None) -> float:
        """Age of the last valid input at ``now_s`` [s] (since ``start_s`` if none yet)."""
        return now_s - (self._start_s if last_valid_s is None else last_valid_s)

    def is_fresh(self, now_s: float, last_valid_s: float | None) -> bool:
        """True if the input is younger than ``timeout_s`` (and some input was received)."""
        return (
            last_valid_s is not None
            and self.age(now_s, last_valid_s) < self.timeout_s - TIME_EPS_S
        )

    def update(self, now_s: float, last_valid_s: float | None) -> bool:
        """Check staleness at ``now_s``.

        Returns:
            True exactly when this call trips the watchdog (fresh -> latched).
        """
        if self._latched or self.age(now_s, last_valid_s) < self.timeout_s - TIME_EPS_S:
            return False
        self._latched = True
        self.trips += 1
        return True

    def rearm(self, now_s: float, last_valid_s: float | None) -> bool:
        """Clear the latch if the input is fresh at ``now_s``.

        Returns:
            True if the watchdog is (now) not latched.
        """
        if self._latched and self.is_fresh(now_s, last_valid_s):
            self._latched = False
        return not self._latched


def next_deadline(deadline_s: float, period_s: float, now_s: float) -> float:
    """The next deadline [s] on a fixed grid of period_s [s]; after a stall, one period from
    now_s (never in the past, so a late loop sleeps instead of spinning)."""
    deadline_s += period_s
    return deadline_s if deadline_s > now_s else now_s + period_s
