"""ctcs — Capability-Tradeoff Contact Selection for a Go2 + NERO legged mobile manipulator."""

from __future__ import annotations

__version__ = "0.1.0"
