"""How a task's end-effector load is realised in the twin (``ctcs sim``, ``ctcs twin``).

The task's ``ee_wrench`` is the wrench the environment applies to the end effector (force [N],
moment [N·m], world axes). The paper's hardware trials hang a load on the end effector ("we
apply a downward load, and the end-effector sustains it"): a mass, whose inertia the arm feels
and whose reading on the wrist sensor is f − m a while the end effector accelerates. The twin
does the same with its downward part; it has no mass to put behind a sideways or upward force,
so that part (and any moment) is an external wrench.

* ``"hung"`` (the default): a mass m = max(0, −f_z)/g [kg] hung on the end effector
  (:func:`hung_mass_kg`; the twin's body ``ee_payload``), the rest (f − m g, and the moment) an
  external wrench, so that at rest the end effector carries exactly ``ee_wrench``.
* ``"applied"``: all of it an external wrench on the massless ``ee`` body; the wrist sensor
  then reads ``ee_wrench`` exactly whatever the motion.

The controller plans with ``ee_wrench`` alone in either case: the hung mass's inertia is a
model error it has to ride out, as on the robot. Light module (numpy only), so the command
line can name the choices without importing MuJoCo.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

import numpy as np

#: Gravity along −z [m/s²]: the twin's (MuJoCo ``opt.gravity``) and Pinocchio's default, which
#: the controller's model uses.
GRAVITY_MPS2 = 9.81

EeLoad = Literal["hung", "applied"]
EE_LOADS: tuple[str, ...] = get_args(EeLoad)
DEFAULT_EE_LOAD: EeLoad = "hung"  #: the one default of ``SimConfig`` and ``TwinProcessConfig``


def hung_mass_kg(ee_wrench: np.ndarray, gravity_mps2: float = GRAVITY_MPS2) -> float:
    """The mass [kg] that carries the downward part of an end-effector load: max(0, −f_z)/g.

    ee_wrench (6,): force [N] and moment [N·m] applied to the end effector, world axes."""
    w = np.asarray(ee_wrench, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise ValueError(f"wrench must be 6 finite numbers, got shape {w.shape}")
    if not (math.isfinite(gravity_mps2) and gravity_mps2 > 0):
        raise ValueError(f"gravity must be > 0, got {gravity_mps2}")
    return max(0.0, -float(w[2])) / gravity_mps2


def ee_payload_kg_for(ee_wrench: np.ndarray, ee_load: str) -> float:
    """The mass [kg] to hang on the end effector for the load ee_wrench (6,) realised as
    ``ee_load`` (one of :data:`EE_LOADS`)."""
    if ee_load not in EE_LOADS:
        raise ValueError(f"ee_load must be one of {EE_LOADS}, got {ee_load!r}")
    return hung_mass_kg(ee_wrench) if ee_load == "hung" else 0.0
