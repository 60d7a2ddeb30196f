"""Settings of the closed-loop simulation (``ctcs sim``); the defaults live here and only here.

The controller's own values (rates, gains, horizon, weights) live in configs/controller.yaml;
the twin's physical parameters in :class:`ctcs.twin.model.TwinParams`; this dataclass only
holds what the closed loop itself decides: how the selected configuration is obtained, when
the robot counts as fallen, and the thresholds of the metrics (docs/controller.md,
"Closed loop").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ctcs.loads import DEFAULT_EE_LOAD, EE_LOADS


class SimConfigError(ValueError):
    """A closed-loop setting is out of range; the message names it."""


@dataclass(frozen=True)
class SimConfig:
    """Closed-loop settings.

    Selection of the configuration to track (when none is given): ``ctcs`` method with
    ``candidates_per_surface`` per surface and ``seed``.

    Fall detection: the run stops as fallen when the base height drops below
    ``fall_height_fraction`` of its initial height, the base tilts by more than
    ``fall_tilt_rad`` from its initial attitude, or the state becomes non-finite.

    Start: see ``resolve_start_penetration``.

    Metrics: the plate counts as in contact with the selected surface at a tick when the
    summed normal force between the plate geom and that surface's geom exceeds
    ``contact_force_threshold_N``.
    """

    duration_s: float = 10.0                 #: simulated time [s]
    candidates_per_surface: int = 200        #: selection: candidates per surface
    seed: int = 0                            #: selection: sampling seed
    selection_method: str = "ctcs"           #: selection: method (ctcs.selection METHODS)
    #: selection: walking, the best candidate whose trot phases balance over a cycle
    #: (ctcs.capability.trot); None: configs/ctcs.yaml ``ctcs.trot_balance``
    trot_balance: bool | None = None
    fall_height_fraction: float = 0.6        #: fallen below this × initial base height
    fall_tilt_rad: float = 0.6               #: fallen beyond this base tilt [rad]
    contact_force_threshold_N: float = 1.0   #: plate–surface normal force for "in contact" [N]
    #: Move the start state out of the support along its normal by the plate's penetration
    #: depth (the candidate's contact point lies on the plane, C1, but a tilted plate's corner
    #: can sit a few mm inside it, which the stiff contact turns into a kick of hundreds of N).
    resolve_start_penetration: bool = True
    #: How the twin's plate touches the support: "pad" — a domed pad whose apex is the
    #: surface's robot point (plate_face or plate_edge), i.e. the point contact the LP and the
    #: controller model; "box" — the flat plate box (against a large plane a tilted plate then
    #: touches with one corner); "auto" — the box against bars (a 4 cm bar is narrower than the
    #: 10 cm plate: their contact is the bar's line on the flat face, wherever on the plate it
    #: lies, while a pad would put it at plate_face even when the selection puts that point
    #: within millimetres of the bar's edge), the pad against walls and table tops.
    plate_contact: str = "auto"
    #: Walking (μ_kinetic) tasks: "explicit" — Coulomb friction μ_k f_n against the slip applied
    #: by the twin (the solver's cone makes a sliding plate hop off the surface); "solver".
    kinetic_friction: str = "explicit"
    #: The task's end-effector load in the twin (:mod:`ctcs.loads`): "hung" — its downward part
    #: a mass hung on the end effector, max(0, −f_z)/g [kg], whose inertia the arm and the wrist
    #: sensor feel (the controller does not model it); "applied" — all of it a massless
    #: external wrench (the wrist sensor then reads it exactly).
    ee_load: str = DEFAULT_EE_LOAD
    video_fps: float = 30.0                  #: --video frame rate [1/s]
    video_width_px: int = 640                #: --video frame width [px]
    video_height_px: int = 480               #: --video frame height [px]

    def __post_init__(self) -> None:
        def pos(name: str) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SimConfigError(f"{name}: must be a finite number > 0, got {v!r}")

        for name in ("duration_s", "fall_tilt_rad", "contact_force_threshold_N", "video_fps"):
            pos(name)
        for name in ("candidates_per_surface", "video_width_px", "video_height_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SimConfigError(f"{name}: must be an integer >= 1, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SimConfigError(f"seed: must be an integer >= 0, got {self.seed!r}")
        if self.trot_balance is not None and not isinstance(self.trot_balance, bool):
            raise SimConfigError(f"trot_balance: must be true, false or None, got {self.trot_balance!r}")
        if self.plate_contact not in ("auto", "pad", "box"):
            raise SimConfigError(f"plate_contact: must be 'auto', 'pad' or 'box', got {self.plate_contact!r}")
        if self.kinetic_friction not in ("explicit", "solver"):
            raise SimConfigError(f"kinetic_friction: must be 'explicit' or 'solver', got {self.kinetic_friction!r}")
        if self.ee_load not in EE_LOADS:
            raise SimConfigError(f"ee_load: must be one of {EE_LOADS}, got {self.ee_load!r}")
        if not 0.0 < self.fall_height_fraction < 1.0:
            raise SimConfigError(
                f"fall_height_fraction: must be in (0, 1), got {self.fall_height_fraction!r}")
