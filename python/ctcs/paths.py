"""Where the project's own files live at run time."""

from __future__ import annotations

import os
from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def configs_dir() -> Path:
    """The configs directory: ``$CTCS_CONFIG_DIR``, else the copy installed inside the
    package (wheel installs), else the source tree's ``configs/`` (editable installs)."""
    env = os.environ.get("CTCS_CONFIG_DIR")
    candidates = [Path(env)] if env else []
    candidates += [_PACKAGE_DIR / "configs", _PACKAGE_DIR.parents[1] / "configs"]
    for c in candidates:
        if (c / "robot" / "assembly.yaml").is_file():
            return c
    raise FileNotFoundError(
        "ctcs: configs directory not found (looked in: " + ", ".join(map(str, candidates)) + ")"
    )


def cache_dir() -> Path:
    """A writable cache for generated files (composite URDF): ``$CTCS_CACHE_DIR`` or
    ``$XDG_CACHE_HOME/ctcs`` or ``~/.cache/ctcs``."""
    env = os.environ.get("CTCS_CACHE_DIR")
    if env:
        d = Path(env)
    else:
        d = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "ctcs"
    d.mkdir(parents=True, exist_ok=True)
    return d
