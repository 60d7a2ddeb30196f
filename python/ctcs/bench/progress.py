"""A one-line progress counter with ETA on a text stream (stderr by default)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class ProgressLine:
    """``label: done/total  elapsed  ETA``, rewritten in place (``\\r``) on a terminal, one
    line per update otherwise. ``close`` ends the line. A disabled line writes nothing."""

    def __init__(self, label: str, total: int, *, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.label = label
        self.total = int(total)
        self.done = 0
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.perf_counter()
        self._open = False
        self._write()

    def advance(self, n: int = 1) -> None:
        self.done += n
        self._write()

    def close(self) -> None:
        if self.enabled and self._open and self._tty:
            self.stream.write("\n")
            self.stream.flush()
        self._open = False

    def _write(self) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self._t0
        eta = (f"ETA {_hms(elapsed / self.done * (self.total - self.done))}" if self.done
               else "ETA --:--")
        text = f"{self.label}: {self.done}/{self.total}  elapsed {_hms(elapsed)}  {eta}"
        if self._tty:
            self.stream.write("\r" + text + "\x1b[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self._open = True
