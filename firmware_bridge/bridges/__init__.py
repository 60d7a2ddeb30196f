"""Link logic between the controller and the robots, transport-agnostic.

* :mod:`~firmware_bridge.bridges.go2_link` — :class:`Go2Link` (``rt/lowcmd`` /
  ``rt/lowstate``, CRC-checked, 50 ms watchdog -> damping) and :class:`Go2ZenohLink`.
* :mod:`~firmware_bridge.bridges.nero_link` — :class:`NeroLink` (CAN joint targets and
  feedback, 50 ms watchdog -> e-stop / disable / hold).
* :mod:`~firmware_bridge.bridges.watchdog` — the latched :class:`Watchdog`.

Both links take an injectable monotonic clock and a ``tick(now_s)`` that runs the
watchdog, so tests drive them deterministically without processes.
"""

from __future__ import annotations

from firmware_bridge.bridges.go2_link import (
    GO2_NUM_MOTORS,
    LOWCMD_KEY,
    LOWSTATE_KEY,
    Go2Link,
    Go2LinkConfig,
    Go2LinkCounters,
    Go2State,
    Go2ZenohLink,
)
from firmware_bridge.bridges.nero_link import (
    NeroFeedback,
    NeroLink,
    NeroLinkConfig,
    NeroLinkCounters,
    NeroStaleAction,
)
from firmware_bridge.bridges.watchdog import Watchdog

__all__ = [
    "GO2_NUM_MOTORS",
    "LOWCMD_KEY",
    "LOWSTATE_KEY",
    "Go2Link",
    "Go2LinkConfig",
    "Go2LinkCounters",
    "Go2State",
    "Go2ZenohLink",
    "NeroFeedback",
    "NeroLink",
    "NeroLinkConfig",
    "NeroLinkCounters",
    "NeroStaleAction",
    "Watchdog",
]
