"""The MuJoCo twin model, generated from the robot description and the scene (SPEC §1, §8).

The robot part is the composite URDF that Pinocchio loads (``robot.urdf_path``), read by
MuJoCo's URDF importer with every ``<visual>`` / ``<collision>`` element removed (the DAE
visuals cannot be loaded and the convex STLs are not wanted) and with the importer told to
keep every link as its own body and to take masses and inertias from the URDF verbatim::

    <compiler discardvisual="true" fusestatic="false" inertiafromgeom="false"
              balanceinertia="false" boundmass="0" boundinertia="0"/>

After the import, ``discardvisual`` is switched off again (it would drop the twin's own
visual-only geoms) and links without ``<inertial>`` (ee, plate_face, plate_edge) are made
explicitly massless with their inertial frame at the body origin (MuJoCo's compiler would
otherwise give them their parent-relative pose as inertial frame).

Everything else is added with :class:`mujoco.MjSpec`: a free joint ``root_joint`` on the
``base`` body, primitive geometry (foot spheres, trunk box, plate box, visual capsules),
19 torque actuators, the sensors, and the scene (ground plane + the 9 surfaces).

Friction rule. MuJoCo has one friction coefficient per contact. Scene geoms carry
``priority=1`` and robot geoms ``priority=0``, so every robot–environment contact takes
its friction, ``condim``, ``solref`` and ``solimp`` from the environment geom:

* ground: ``scene.ground_mu`` always;
* support surfaces: ``mu_static`` when ``support_friction="static"`` (sticking tasks),
  ``mu_kinetic`` when ``support_friction="kinetic"`` (walking tasks, the plate slides).

Collision filter: robot geoms ``contype=1, conaffinity=2``; environment geoms
``contype=2`` and ``conaffinity`` 1 plus plate bits. The robot therefore never collides with
itself and the environment never with itself; feet, trunk box and plate collide with the
environment, and the legs' and the arm's link boxes (the boxes of the candidates' clearance
filter, :func:`ctcs.model.clearance.robot_link_boxes`; ``contype=32``) with the surfaces'
solids but not the ground (``TwinParams.link_boxes_collide``). Visual-only geoms have ``contype=conaffinity=0``. With
``plate_contact="by_surface"`` the plate box has ``contype=4``, the edge pad ``contype=8`` and
the face pad ``contype=16`` (all ``conaffinity=0``): rails carry bit 4, table tops bit 8, the
wall bit 16, the ground and the table pedestals all three.

Joint order: MuJoCo's joints, qpos and dofs follow the composite URDF tree exactly as
Pinocchio does (checked at build time), so :mod:`ctcs.model.conventions` converts states.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Literal, Mapping

import mujoco
import numpy as np

from ctcs.loads import GRAVITY_MPS2
from ctcs.model import RobotModel, load_robot
from ctcs.model.clearance import robot_link_boxes
from ctcs.model.rotations import matrix_to_quat_xyzw
from ctcs.model.conventions import qpos_mj_to_pin, qpos_pin_to_mj, qvel_mj_to_pin, qvel_pin_to_mj
from ctcs.model.description import (
    BASE_FRAME,
    EE_FRAME,
    PLATE_EDGE_FRAME,
    PLATE_FACE_FRAME,
    PLATE_LINK,
)
from ctcs.scene import Scene, load_scene

log = logging.getLogger(__name__)

#: Physics time step of the twin [s]; the one default (500 Hz, the tracking-layer rate).
TIMESTEP_S = 0.002
#: Name of the free joint on the base (the same name as Pinocchio's root joint).
ROOT_JOINT = "root_joint"
#: Name of the body (welded to ``ee`` at its origin) that carries a hung end-effector load.
EE_PAYLOAD_BODY = "ee_payload"
#: The Go2 IMU link of the URDF.
IMU_LINK = "imu"

SupportFriction = Literal["static", "kinetic"]
SUPPORT_FRICTIONS = ("static", "kinetic")
#: How the plate touches a support: "box" (the plate box collides), or a domed pad whose apex
#: is the named contact point — "face_pad" (plate_face, surfaces with a horizontal normal) or
#: "edge_pad" (plate_edge, table tops); with a pad the box is visual only (docs/controller.md, "Closed loop").
#: "by_surface" — each surface meets the geometry ``ctcs sim`` gives it, by collision bits: the
#: face pad against walls, the box against rails (a 4 cm bar is narrower than the face pad's
#: dome), the edge pad against table tops; for a twin that does not know in advance which
#: surface it will be placed at (``ctcs twin``).
PlateContact = Literal["box", "face_pad", "edge_pad", "by_surface"]
PLATE_CONTACTS = ("box", "face_pad", "edge_pad", "by_surface")
#: How kinetic friction on the support surfaces is realised (``support_friction="kinetic"``):
#: "solver" — MuJoCo's friction cone; "explicit" — the surfaces are frictionless in the solver
#: (condim 1) and :meth:`TwinModel.apply_explicit_friction` adds the Coulomb force μ_k f_n
#: against the slip velocity (docs/controller.md, "Closed loop": MuJoCo's convex contact model makes a sliding
#: contact separate at a normal velocity of order μ|v_t|, so a plate sliding along a wall hops).
KineticFriction = Literal["solver", "explicit"]
KINETIC_FRICTIONS = ("solver", "explicit")

# Collision bitmasks (see module docstring). Three more robot bits, for plate_contact="by_surface":
# the plate box (4) meets only rails, the edge pad (8) only table tops, the face pad (16) only
# the wall; the ground and the table pedestals meet every robot geom.
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 1, 2
_ENV_CONTYPE, _ENV_CONAFFINITY = 2, 1
_PLATE_BOX_BIT, _EDGE_PAD_BIT, _FACE_PAD_BIT = 4, 8, 16
_ENV_ALL = _ENV_CONAFFINITY | _PLATE_BOX_BIT | _EDGE_PAD_BIT | _FACE_PAD_BIT
#: The links' boxes (legs, arm: ctcs.model.clearance) meet the surfaces' solids, not the ground.
_LINK_BOX_BIT = 32
#: by_surface: the plate geometry bit each surface kind carries
_KIND_PLATE_BIT = {"vertical_plane": _FACE_PAD_BIT, "horizontal_bar": _PLATE_BOX_BIT,
                   "horizontal_top": _EDGE_PAD_BIT}


class TwinBuildError(RuntimeError):
    """The twin could not be generated consistently from the description and the scene."""


@dataclass(frozen=True)
class TwinParams:
    """Twin-only physical parameters; the defaults live here and nowhere else.

    Joint damping / armature are not in the URDF (Pinocchio's model has none): they are
    small, twin-only regularisers. The armature also stands in for the motors' reflected
    rotor inertia, which keeps the very light wrist links (nero_link7: 1 g) well
    conditioned at a 2 ms step. Quasi-static models (LPs, gravity compensation) are
    unaffected by either.
    """

    leg_damping_Nms_per_rad: float = 0.1   #: viscous joint damping, Go2 joints [N·m·s/rad]
    arm_damping_Nms_per_rad: float = 0.1   #: viscous joint damping, NERO joints [N·m·s/rad]
    leg_armature_kgm2: float = 0.01        #: reflected rotor inertia, Go2 joints [kg·m²]
    arm_armature_kgm2: float = 0.01        #: reflected rotor inertia, NERO joints [kg·m²]
    #: Contact (solref): time constant [s] and damping ratio. 4 ms = 2 × timestep, the
    #: stiffest MuJoCo accepts without clamping at the default 2 ms step.
    contact_timeconst_s: float = 0.004
    contact_dampratio: float = 1.0
    #: Contact impedance (solimp): d0, dwidth, width [m], midpoint, power.
    contact_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    #: Friction cone: elliptic (exact Coulomb cone; the project's LPs use an inner pyramid,
    #: so a force the LP certifies is inside the twin's cone).
    cone: str = "elliptic"
    #: implicitfast: joint damping and armature treated implicitly at the cost of one
    #: factorisation per step (RK4 costs 4 evaluations and is explicit in the damping,
    #: and MuJoCo's contacts are not smooth enough to profit from a 4th-order method).
    integrator: str = "implicitfast"
    #: Iterations of MuJoCo's noslip post-solver. MuJoCo's friction is a soft constraint, so a
    #: contact under a steady tangential load creeps even well inside the cone: without it the
    #: feet of a robot standing against 30 N sideways moved 4–7 mm in 2 s, those of a 50 N table
    #: stance 4–28 mm in 3 s (docs/twin.md, "No creep"). 0 turns it off.
    noslip_iterations: int = 10
    trunk_box_m: tuple[float, float, float] = (0.3762, 0.0935, 0.114)  #: Go2 trunk (x, y, z)
    touch_margin_m: float = 0.004   #: foot touch-sensor sphere = foot radius + this [m]
    ground_size_m: float = 12.0     #: half-extent of the (visual) ground plane [m]
    #: Domed contact pads (``plate_contact``): sphere radii [m]. The face pad's apex is
    #: plate_face (a 2 cm dome: the contact stays within r·tilt of the point); the edge pad's
    #: apex is plate_edge (half the plate thickness: a rounded lower edge flush with the faces).
    plate_face_pad_radius_m: float = 0.02
    plate_edge_pad_radius_m: float = 0.005
    #: Explicit kinetic friction: regularising slip speed v_ε of F = −μ f_n v_t / √(|v_t|² + v_ε²)
    #: [m/s] (below ~v_ε the force fades linearly, which keeps it smooth through zero slip).
    explicit_friction_slip_reg_mps: float = 0.005
    #: The hung end-effector load (``ee_payload_kg``) is a solid sphere of this radius centred
    #: on the ``ee`` origin [m]: its rotational inertia 2/5 m r².
    ee_payload_radius_m: float = 0.03
    #: The legs' and the arm's links collide with the surfaces' solids as the boxes of the
    #: candidates' clearance filter (the feet, trunk and plate always collide).
    link_boxes_collide: bool = True


@dataclass(frozen=True, eq=False)
class TwinModel:
    """A compiled twin: the ``mjModel`` (constant but for the hung end-effector mass,
    :meth:`hang_ee_payload`) and the index maps into it.

    All index arrays are read-only ``int`` arrays; joint-indexed arrays follow the
    Pinocchio tree order (``robot.joint_order.actuated``: FL, FR, RL, RR legs, then
    nero_joint1..7). Foot-indexed arrays follow ``robot.description.foot_frames``.
    """

    model: mujoco.MjModel
    support_friction: SupportFriction
    joint_names: tuple[str, ...]      #: the 19 actuated joints, tree order
    base_qpos_adr: int                #: qpos[adr:adr+7] = position (3), quaternion w x y z (4)
    base_qvel_adr: int                #: qvel[adr:adr+6] = world linear, body angular velocity
    joint_ids: np.ndarray             #: (19,) MuJoCo joint ids
    joint_qpos_adr: np.ndarray        #: (19,) qpos addresses
    joint_dof_adr: np.ndarray         #: (19,) dof (qvel / qfrc) addresses
    actuator_ids: np.ndarray          #: (19,) motor actuator ids; ctrl = joint torque [N·m]
    torque_limit_Nm: np.ndarray       #: (19,) ctrlrange / forcerange half-width [N·m]
    foot_names: tuple[str, str, str, str]
    foot_body_ids: np.ndarray         #: (4,)
    foot_geom_ids: np.ndarray         #: (4,) collision spheres
    foot_site_ids: np.ndarray         #: (4,) touch-sensor sites
    base_body_id: int
    trunk_geom_id: int
    plate_geom_id: int
    ee_body_id: int
    ee_site_id: int
    imu_site_id: int
    ground_geom_id: int
    surface_geom_ids: Mapping[str, int]   #: surface name → collision geom id
    sensor_slices: Mapping[str, slice]    #: sensor name → slice into data.sensordata
    frame_body_ids: Mapping[str, int] = field(default_factory=dict)  #: named frames → body
    plate_contact: str = "box"        #: see :data:`PlateContact`
    #: the plate geom that meets a wall: ``plate_geom_id`` (box) or the (face) pad
    plate_contact_geom_id: int = -1
    #: every plate geom that collides with the environment (three with "by_surface")
    plate_contact_geom_ids: tuple[int, ...] = ()
    #: explicit kinetic friction: surface geom id → μ_k (empty: friction from the solver)
    explicit_friction_mu: Mapping[int, float] = field(default_factory=dict)
    explicit_friction_slip_reg_mps: float = TwinParams.explicit_friction_slip_reg_mps  #: see :class:`TwinParams`
    #: body ``ee_payload`` (welded to ``ee`` at its origin: the hung load) and its visual geom
    ee_payload_body_id: int = -1
    ee_payload_geom_id: int = -1
    ee_payload_radius_m: float = TwinParams.ee_payload_radius_m  #: see :class:`TwinParams`
    #: the legs' and the arm's link boxes (empty unless ``TwinParams.link_boxes_collide``)
    link_box_geom_ids: tuple[int, ...] = ()

    def link_contacts(self, data: mujoco.MjData) -> int:
        """How many active contacts a link box (leg or arm) has with a surface's solid."""
        if data.ncon == 0 or not self.link_box_geom_ids:
            return 0
        pairs = np.asarray(data.contact.geom)   # (ncon, 2) geom ids
        return int(np.isin(pairs, self.link_box_geom_ids).any(axis=1).sum())

    @property
    def ee_payload_kg(self) -> float:
        """The mass [kg] hung on the end effector (:mod:`ctcs.loads`; :meth:`hang_ee_payload`)."""
        return float(self.model.body_mass[self.ee_payload_body_id])

    def hang_ee_payload(self, mass_kg: float) -> None:
        """Hang mass_kg [kg] (≥ 0) on the end effector: a solid sphere of
        ``ee_payload_radius_m`` at the ``ee`` origin. This changes the model, i.e. every
        ``mjData`` of it, from its next step on; MuJoCo's derived constants (subtree masses,
        inverse weights) are recomputed as a compile would (tested against a twin built with
        the mass). Call :meth:`set_ee_wrench` afterwards: its applied part depends on the mass.
        :meth:`copy` first where other users of this model must not see it."""
        m_kg = float(mass_kg)
        if not (math.isfinite(m_kg) and m_kg >= 0.0):
            raise ValueError(f"payload mass must be a finite number >= 0 kg, got {mass_kg!r}")
        m, b = self.model, self.ee_payload_body_id
        if m.body_mass[b] == m_kg:
            return
        m.body_mass[b] = m_kg
        m.body_inertia[b] = 0.4 * m_kg * self.ee_payload_radius_m ** 2
        m.geom_rgba[self.ee_payload_geom_id, 3] = 1.0 if m_kg > 0 else 0.0
        mujoco.mj_setConst(m, mujoco.MjData(m))

    def copy(self) -> TwinModel:
        """The same twin with its own copy of the ``mjModel`` (for :meth:`hang_ee_payload`)."""
        return dataclasses.replace(self, model=copy.copy(self.model))

    # ---------------------------------------------------------------- state
    def make_data(self) -> mujoco.MjData:
        """A fresh scratch ``mjData`` for this model."""
        return mujoco.MjData(self.model)

    def set_pin_state(self, data: mujoco.MjData, q: np.ndarray,
                      v: np.ndarray | None = None) -> None:
        """Write a Pinocchio state into ``data`` (no forward call).

        q: Pinocchio configuration (26,) [m, xyzw, rad]; v: Pinocchio velocity (25,) or
        None for zero."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f"q must have shape ({self.model.nq},), got {q.shape}")
        data.qpos[:] = qpos_pin_to_mj(q)
        data.qvel[:] = 0.0 if v is None else qvel_pin_to_mj(q, v)

    def pin_state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The state of ``data`` in Pinocchio's conventions: (q (26,), v (25,))."""
        return qpos_mj_to_pin(data.qpos), qvel_mj_to_pin(data.qpos, data.qvel)

    # ---------------------------------------------------------------- sensors
    def sensor(self, data: mujoco.MjData, name: str) -> np.ndarray:
        """A copy of one sensor's output (dim,)."""
        try:
            return data.sensordata[self.sensor_slices[name]].copy()
        except KeyError:
            have = ", ".join(self.sensor_slices)
            raise KeyError(f"unknown sensor '{name}' (have {have})") from None

    def foot_touch_N(self, data: mujoco.MjData) -> np.ndarray:
        """Touch sensors (4,) [N]: summed normal contact force inside each foot site."""
        return np.array([data.sensordata[self.sensor_slices[f"{f}_touch"]][0]
                         for f in self.foot_names])

    def foot_contact_forces(self, data: mujoco.MjData) -> np.ndarray:
        """Total contact force (4, 3) [N] that the environment applies to each foot sphere,
        world axes, summed over all active contacts of that foot geom (needs mj_forward or
        mj_step to have run)."""
        out = np.zeros((4, 3))
        f6 = np.zeros(6)
        index = {int(g): i for i, g in enumerate(self.foot_geom_ids)}
        for k in range(data.ncon):
            c = data.contact[k]
            i1, i2 = index.get(int(c.geom1)), index.get(int(c.geom2))
            if i1 is None and i2 is None:
                continue
            mujoco.mj_contactForce(self.model, data, k, f6)
            # Contact frame rows = axes (normal first, from geom1 to geom2); the force is
            # the one geom1 applies to geom2.
            f_world = c.frame.reshape(3, 3).T @ f6[:3]
            if i2 is not None:
                out[i2] += f_world
            if i1 is not None:
                out[i1] -= f_world
        return out

    def measured_ee_wrench(self, data: mujoco.MjData) -> np.ndarray:
        """The wrist F/T sensor as the wrench (6,) (force [N], moment about the ``ee``
        origin [N·m], world axes) that the environment applies to the end effector.

        MuJoCo's force/torque sensors at ``ee_site`` report, in the site frame, the wrench
        the flange exerts on the (massless) ``ee`` body, i.e. minus the external load."""
        R = data.site_xmat[self.ee_site_id].reshape(3, 3)
        f = data.sensordata[self.sensor_slices["ee_force"]]
        t = data.sensordata[self.sensor_slices["ee_torque"]]
        return -np.concatenate([R @ f, R @ t])

    # ---------------------------------------------------------------- plate contact
    def plate_penetration(self, data: mujoco.MjData,
                          surface_geom_id: int | None = None) -> tuple[float, np.ndarray]:
        """The deepest penetration [m] (≥ 0) of the plate's contact geom into a support surface
        (any, or only ``surface_geom_id``) and the unit world direction that moves the robot
        out of it (zeros without penetration). Reads ``data.contact`` (after mj_forward)."""
        surfaces = (set(int(g) for g in self.surface_geom_ids.values()) if surface_geom_id is None
                    else {int(surface_geom_id)})
        plates = set(self.plate_contact_geom_ids)
        depth, out = 0.0, np.zeros(3)
        for k in range(data.ncon):
            c = data.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if -float(c.dist) <= depth or not ({g1, g2} & surfaces and {g1, g2} & plates):
                continue
            n = np.array(c.frame[:3], dtype=float)  # from geom1 to geom2
            depth, out = -float(c.dist), (n if g2 in plates else -n)
        return depth, out

    def plate_normal_forces_N(self, data: mujoco.MjData) -> dict[str, float]:
        """Summed normal contact force [N] between the plate's contact geom and each support
        surface it touches (surface name → force; surfaces without contact are absent).
        Reads ``data.contact`` and the constraint forces (after mj_forward or mj_step)."""
        name_of = {int(g): n for n, g in self.surface_geom_ids.items()}
        plates = set(self.plate_contact_geom_ids)
        out: dict[str, float] = {}
        f6 = np.zeros(6)
        for k in range(data.ncon):
            c = data.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            other = g2 if g1 in plates else g1 if g2 in plates else None
            if other is None or other not in name_of:
                continue
            mujoco.mj_contactForce(self.model, data, k, f6)
            out[name_of[other]] = out.get(name_of[other], 0.0) + float(f6[0])
        return out

    def back_off_plate(self, data: mujoco.MjData, iterations: int = 3) -> float:
        """Move the robot (base translation) out of the plate's deepest penetration into a
        support surface along the contact normal, ``iterations`` times at most (a tilted plate
        box touches with a corner; C1 puts the contact point, not the corner, on the plane).
        Calls mj_forward; returns the distance moved [m]."""
        moved = 0.0
        mujoco.mj_forward(self.model, data)
        for _ in range(iterations):
            depth, n = self.plate_penetration(data)
            if depth <= 0.0:
                break
            data.qpos[self.base_qpos_adr:self.base_qpos_adr + 3] += depth * n
            moved += depth
            mujoco.mj_forward(self.model, data)
        return moved

    # ---------------------------------------------------------------- explicit friction
    def apply_explicit_friction(self, data: mujoco.MjData) -> float:
        """Kinetic (Coulomb) friction of the surfaces in ``explicit_friction_mu``: for each of
        their contacts with the robot, F = −μ_k f_n v_t / √(|v_t|² + v_ε²) at the contact point
        (f_n: the contact's normal force [N] from the last step, v_t: the robot point's slip
        velocity along the surface [m/s]), written into ``data.qfrc_applied`` (overwritten:
        the twin uses qfrc_applied for nothing else). Call once before every ``mj_step``.
        Returns the total friction force magnitude applied [N]."""
        data.qfrc_applied[:] = 0.0
        if not self.explicit_friction_mu:
            return 0.0
        m = self.model
        f6 = np.zeros(6)
        vel = np.zeros(6)
        total = 0.0
        eps2 = self.explicit_friction_slip_reg_mps ** 2
        for k in range(data.ncon):
            c = data.contact[k]
            g1, g2 = int(c.geom1), int(c.geom2)
            if g1 in self.explicit_friction_mu:
                env, rob, sign = g1, g2, 1.0    # frame normal points from geom1 (env) to the robot
            elif g2 in self.explicit_friction_mu:
                env, rob, sign = g2, g1, -1.0
            else:
                continue
            mujoco.mj_contactForce(m, data, k, f6)
            fn = float(f6[0])
            if fn <= 0.0:
                continue
            n = sign * np.asarray(c.frame[:3])   # unit normal into the robot
            body = int(m.geom_bodyid[rob])
            mujoco.mj_objectVelocity(m, data, mujoco.mjtObj.mjOBJ_BODY, body, vel, 0)
            p = np.asarray(c.pos)
            v = vel[3:] + np.cross(vel[:3], p - data.xpos[body])
            vt = v - (v @ n) * n
            force = -self.explicit_friction_mu[env] * fn * vt / math.sqrt(vt @ vt + eps2)
            mujoco.mj_applyFT(m, data, force, np.zeros(3), p, body, data.qfrc_applied)
            total += float(np.linalg.norm(force))
        return total

    # ---------------------------------------------------------------- loads
    def set_ee_wrench(self, data: mujoco.MjData, wrench_world: np.ndarray) -> None:
        """Load the end effector with a wrench (6,) (force [N], moment [N·m], world axes,
        applied TO the end effector at the ``ee`` frame origin); it stays until changed.

        The weight of the hung mass (``ee_payload_kg``) is part of the load: the external
        wrench applied is the rest, w − m g, so that at rest the end effector carries exactly w
        whatever the hung mass. In motion the wrist sensor reads w − m a (a: the ``ee``
        origin's acceleration [m/s²])."""
        w = np.asarray(wrench_world, dtype=float)
        if w.shape != (6,) or not np.all(np.isfinite(w)):
            raise ValueError(f"wrench must be 6 finite numbers, got shape {w.shape}")
        ext = w.copy()
        ext[:3] -= self.ee_payload_kg * np.asarray(self.model.opt.gravity, dtype=float)
        data.xfrc_applied[self.ee_body_id] = ext


def _strip_urdf(urdf_text: str) -> str:
    """The URDF with every visual/collision element removed and the MuJoCo compiler
    settings of the module docstring added."""
    root = ET.fromstring(urdf_text)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for e in root.findall("mujoco"):
        root.remove(e)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", discardvisual="true", fusestatic="false",
                  inertiafromgeom="false", balanceinertia="false", boundmass="0",
                  boundinertia="0")
    if "<mesh" in ET.tostring(root, encoding="unicode"):
        raise TwinBuildError("mesh geometry left in the URDF after stripping")
    return ET.tostring(root, encoding="unicode")


def build_twin_spec(robot: RobotModel | None = None, scene: Scene | None = None, *,
                    support_friction: SupportFriction = "static",
                    timestep_s: float = TIMESTEP_S,
                    params: TwinParams | None = None,
                    plate_contact: PlateContact = "box",
                    kinetic_friction: KineticFriction = "solver") -> mujoco.MjSpec:
    """The twin as an (uncompiled) :class:`mujoco.MjSpec`.

    robot: the composite robot (default :func:`ctcs.model.load_robot`); scene: the
    environment (default :func:`ctcs.scene.load_scene`); timestep_s: physics step [s];
    params: twin-only parameters (:class:`TwinParams`).

    support_friction — MuJoCo has ONE friction coefficient per contact, so the twin must
    pick one per surface: ``"static"`` gives every support surface its ``mu_static``
    (sticking tasks: the plate must hold still), ``"kinetic"`` its ``mu_kinetic``
    (walking tasks: the plate slides along the surface). The ground always uses
    ``scene.ground_mu``. Environment geoms have the higher priority, so their coefficient
    is the contact's coefficient whatever the robot geom's own value.

    plate_contact — :data:`PlateContact`: the default "box" lets the plate box collide (a
    tilted flat plate then touches a support with one corner); "face_pad" / "edge_pad" make
    the box visual only and add a domed pad (a sphere, ``params.plate_*_pad_radius_m``) whose
    apex is plate_face / plate_edge, so the twin's contact is the point contact that the LP
    and the controller model.

    kinetic_friction — :data:`KineticFriction`: with "explicit" (walking tasks) the support
    surfaces are frictionless in the solver (condim 1) and the caller adds their kinetic
    friction with :meth:`TwinModel.apply_explicit_friction` before every step.

    Every twin has the massless body ``ee_payload``, welded to ``ee`` at its origin, with a
    visual sphere of ``params.ee_payload_radius_m`` (hidden while massless), on which
    :meth:`TwinModel.hang_ee_payload` hangs a load's mass.
    """
    if kinetic_friction not in KINETIC_FRICTIONS:
        raise ValueError(f"kinetic_friction must be one of {KINETIC_FRICTIONS}, got {kinetic_friction!r}")
    if kinetic_friction == "explicit" and support_friction != "kinetic":
        raise ValueError("kinetic_friction='explicit' needs support_friction='kinetic'")
    if plate_contact not in PLATE_CONTACTS:
        raise ValueError(f"plate_contact must be one of {PLATE_CONTACTS}, got {plate_contact!r}")
    if support_friction not in SUPPORT_FRICTIONS:
        raise ValueError(
            f"support_friction must be 'static' or 'kinetic', got {support_friction!r}")
    if not (timestep_s > 0 and math.isfinite(timestep_s)):
        raise ValueError(f"timestep_s must be > 0, got {timestep_s}")
    robot = robot if robot is not None else load_robot()
    scene = scene if scene is not None else load_scene()
    p = params if params is not None else TwinParams()
    desc = robot.description

    spec = mujoco.MjSpec.from_string(_strip_urdf(robot.urdf_path.read_text()))
    c = spec.compiler
    if (c.fusestatic or c.balanceinertia or c.boundmass != 0 or c.boundinertia != 0
            or c.inertiafromgeom != mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE):
        raise TwinBuildError("MuJoCo compiler settings were not applied to the URDF import")
    spec.modelname = "ctcs_twin"
    # discardvisual only served the URDF import; keep our own visual-only geoms.
    c.discardvisual = False

    # Links without <inertial> (ee, plate_face, plate_edge) come in with an undefined
    # inertial frame, which MuJoCo's compiler then fills with the body's own pose in its
    # parent (wrong frame: xfrc_applied on ee would act off the ee origin). Make them
    # explicitly massless with the inertial frame at the body origin.
    for b in spec.bodies:
        if b.name != "world" and not b.explicitinertial and b.mass == 0.0:
            b.ipos, b.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
            b.inertia = [0.0, 0.0, 0.0]
            b.explicitinertial = True

    # ---- options
    o = spec.option
    o.timestep = timestep_s
    o.gravity = [0.0, 0.0, -GRAVITY_MPS2]
    o.integrator = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                    "euler": mujoco.mjtIntegrator.mjINT_EULER}[p.integrator]
    if type(p.noslip_iterations) is not int or p.noslip_iterations < 0:
        raise ValueError(f"noslip_iterations must be an int >= 0, got {p.noslip_iterations!r}")
    o.noslip_iterations = p.noslip_iterations
    o.cone = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC,
              "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}[p.cone]
    solref = [p.contact_timeconst_s, p.contact_dampratio]
    solimp = list(p.contact_solimp)

    def body(name: str) -> mujoco.MjsBody:
        b = spec.body(name)
        if b is None:
            raise TwinBuildError(f"body '{name}' is missing from the imported URDF")
        return b

    def robot_geom(b: mujoco.MjsBody, name: str, gtype: mujoco.mjtGeom, size, pos=(0, 0, 0),
                   rgba=(0.6, 0.6, 0.6, 1.0)) -> mujoco.MjsGeom:
        g = b.add_geom(name=name, type=gtype, size=list(size), pos=list(pos), rgba=list(rgba))
        g.contype, g.conaffinity, g.condim, g.priority = _ROBOT_CONTYPE, _ROBOT_CONAFFINITY, 3, 0
        g.solref, g.solimp, g.group = solref, solimp, 0
        return g

    # ---- robot: free base, primitive geometry, sites
    base = body(desc.base_link)
    base.add_freejoint(name=ROOT_JOINT)
    robot_geom(base, "trunk", mujoco.mjtGeom.mjGEOM_BOX, [0.5 * s for s in p.trunk_box_m],
               rgba=(0.25, 0.25, 0.28, 1.0))
    plate_box = robot_geom(body(PLATE_LINK), "plate", mujoco.mjtGeom.mjGEOM_BOX,
                           [0.5 * s for s in desc.plate.size_m], rgba=(0.85, 0.55, 0.15, 1.0))
    if plate_contact != "box":
        # The frames' z axes are the outward normals (configs/robot/assembly.yaml), so a sphere
        # centred r behind the frame origin has its apex at the contact point.
        plate_box.contype = plate_box.conaffinity = 0
        # (frame, radius, geom name, by_surface collision bit or None: the robot's own bits)
        pads = {"face_pad": ((PLATE_FACE_FRAME, p.plate_face_pad_radius_m, "plate_pad", None),),
                "edge_pad": ((PLATE_EDGE_FRAME, p.plate_edge_pad_radius_m, "plate_pad", None),),
                "by_surface": ((PLATE_FACE_FRAME, p.plate_face_pad_radius_m, "plate_face_pad",
                                _FACE_PAD_BIT),
                               (PLATE_EDGE_FRAME, p.plate_edge_pad_radius_m, "plate_edge_pad",
                                _EDGE_PAD_BIT))}[plate_contact]
        for frame, r, name, bit in pads:
            if not (r > 0 and math.isfinite(r)):
                raise ValueError(f"plate pad radius must be > 0, got {r}")
            pad = robot_geom(body(frame), name, mujoco.mjtGeom.mjGEOM_SPHERE, [r, 0, 0],
                             pos=(0.0, 0.0, -r), rgba=(0.2, 0.2, 0.2, 1.0))
            if bit is not None:
                pad.contype, pad.conaffinity = bit, 0
        if plate_contact == "by_surface":
            plate_box.contype = _PLATE_BOX_BIT
    for foot in desc.foot_frames:
        fb = body(foot)
        robot_geom(fb, f"{foot}_sphere", mujoco.mjtGeom.mjGEOM_SPHERE,
                   [desc.foot_radius_m, 0, 0], rgba=(0.1, 0.1, 0.1, 1.0))
        fb.add_site(name=f"{foot}_site", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[desc.foot_radius_m + p.touch_margin_m, 0, 0], rgba=[0, 0, 0, 0])
    if p.link_boxes_collide:
        for k, lb in enumerate(b for b in robot_link_boxes(robot) if b.frame not in desc.foot_frames):
            quat = matrix_to_quat_xyzw(np.array(lb.axes))
            g = robot_geom(body(lb.frame), f"{lb.frame}_link_box_{k}", mujoco.mjtGeom.mjGEOM_BOX,
                           list(lb.half_extents_m), pos=lb.centre_m, rgba=(0.9, 0.5, 0.1, 0.0))
            g.quat = [quat[3], quat[0], quat[1], quat[2]]
            g.contype, g.conaffinity, g.group = _LINK_BOX_BIT, 0, 3
    for frame in (EE_FRAME, PLATE_FACE_FRAME, PLATE_EDGE_FRAME):
        body(frame).add_site(name=f"{frame}_site", size=[0.005, 0, 0], rgba=[1, 0, 0, 1])
    body(IMU_LINK).add_site(name="imu_site", size=[0.005, 0, 0], rgba=[0, 1, 0, 1])
    payload = body(EE_FRAME).add_body(name=EE_PAYLOAD_BODY, pos=[0.0, 0.0, 0.0])
    payload.mass, payload.inertia = 0.0, [0.0, 0.0, 0.0]
    payload.ipos, payload.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    payload.explicitinertial = True
    pg = payload.add_geom(name=EE_PAYLOAD_BODY, type=mujoco.mjtGeom.mjGEOM_SPHERE,
                          size=[p.ee_payload_radius_m, 0, 0], rgba=[0.3, 0.3, 0.35, 0.0])
    pg.contype = pg.conaffinity = 0
    pg.group = 1
    _add_visual_capsules(spec, base)

    # ---- joints and actuators (Pinocchio tree order)
    for name in robot.joint_order.actuated:
        j = spec.joint(name)
        if j is None:
            raise TwinBuildError(f"joint '{name}' is missing from the imported URDF")
        arm = name.startswith("nero_")
        # MuJoCo 4 damping is (linear, polynomial terms...): linear only.
        j.damping = [p.arm_damping_Nms_per_rad if arm else p.leg_damping_Nms_per_rad, 0.0, 0.0]
        j.armature = p.arm_armature_kgm2 if arm else p.leg_armature_kgm2
        j.frictionloss = 0.0
        limit = float(robot.model.effortLimit[robot.v_index(name)])
        if not limit > 0:
            raise TwinBuildError(f"joint '{name}': URDF effort limit must be > 0, got {limit}")
        a = spec.add_actuator(name=f"{name}_motor", target=name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_motor()
        a.gear = [1.0, 0, 0, 0, 0, 0]
        a.ctrlrange = [-limit, limit]
        a.forcerange = [-limit, limit]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE

    # ---- sensors
    S, O = mujoco.mjtSensor, mujoco.mjtObj
    for sname, stype, site in (("ee_force", S.mjSENS_FORCE, "ee_site"),
                               ("ee_torque", S.mjSENS_TORQUE, "ee_site"),
                               ("imu_quat", S.mjSENS_FRAMEQUAT, "imu_site"),
                               ("imu_gyro", S.mjSENS_GYRO, "imu_site"),
                               ("imu_acc", S.mjSENS_ACCELEROMETER, "imu_site")):
        spec.add_sensor(name=sname, type=stype, objtype=O.mjOBJ_SITE, objname=site)
    for foot in desc.foot_frames:
        spec.add_sensor(name=f"{foot}_touch", type=S.mjSENS_TOUCH, objtype=O.mjOBJ_SITE,
                        objname=f"{foot}_site")

    # ---- environment
    wb = spec.worldbody

    def env_geom(name: str, gtype: mujoco.mjtGeom, size, pos, mu: float,
                 rgba) -> mujoco.MjsGeom:
        g = wb.add_geom(name=name, type=gtype, size=list(size), pos=list(pos), rgba=list(rgba))
        g.contype, g.conaffinity, g.condim, g.priority = _ENV_CONTYPE, _ENV_CONAFFINITY, 3, 1
        g.friction = [mu, 0.005, 0.0001]
        g.solref, g.solimp = solref, solimp
        return g

    env_geom("ground", mujoco.mjtGeom.mjGEOM_PLANE, [p.ground_size_m, p.ground_size_m, 0.05],
             [0, 0, 0], scene.ground_mu, (0.55, 0.6, 0.55, 1.0)).conaffinity = _ENV_ALL
    colours = {"vertical_plane": (0.7, 0.7, 0.75, 1.0), "horizontal_top": (0.55, 0.4, 0.3, 1.0),
               "horizontal_bar": (0.4, 0.45, 0.6, 1.0)}
    for s in scene.surfaces:
        # the scene's solids (ctcs.scene, "Solids"): the surface's own box, then a pedestal
        (lo, hi), *rest = s.solids_m
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        mu = s.mu_static if support_friction == "static" else s.mu_kinetic
        sg = env_geom(f"surface_{s.name}", mujoco.mjtGeom.mjGEOM_BOX, half, centre, mu,
                      colours[s.kind])
        sg.conaffinity = _ENV_CONAFFINITY | _KIND_PLATE_BIT[s.kind] | _LINK_BOX_BIT
        if kinetic_friction == "explicit":
            sg.condim = 1
        for lo, hi in rest:  # a table's pedestal under the far part of its top
            env_geom(f"surface_{s.name}_pedestal", mujoco.mjtGeom.mjGEOM_BOX, 0.5 * (hi - lo),
                     0.5 * (lo + hi), mu, colours[s.kind]).conaffinity = _ENV_ALL | _LINK_BOX_BIT
        if s.kind == "horizontal_bar":  # posts beyond the ends, for looks only
            r = 0.5 * s.params["face_height_m"] * 0.6
            for x in (centre[0] - half[0] - r, centre[0] + half[0] + r):
                g = wb.add_geom(name=f"surface_{s.name}_post_{'a' if x < centre[0] else 'b'}",
                                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                                fromto=[x, centre[1], 0.0, x, centre[1], centre[2] + half[2]],
                                size=[r, 0, 0], rgba=list(colours[s.kind]))
                g.contype = g.conaffinity = 0
                g.group = 1
    log.debug("twin spec built: %d surfaces, support friction %s", len(scene.surfaces),
              support_friction)
    return spec


def _add_visual_capsules(spec: mujoco.MjSpec, base: mujoco.MjsBody) -> None:
    """Non-colliding capsules along the leg and arm links, for looks (group 1)."""
    radius = {"nero": 0.03, "": 0.018}

    def walk(b: mujoco.MjsBody) -> None:
        for child in b.bodies:
            if b is not base and b.name != PLATE_LINK and not child.name.endswith("_rotor"):
                offset = np.asarray(child.pos, dtype=float)
                if np.linalg.norm(offset) > 0.02:
                    r = radius["nero"] if b.name.startswith("nero") else radius[""]
                    g = b.add_geom(name=f"{b.name}_to_{child.name}_visual",
                                   type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                   fromto=[0, 0, 0, *offset.tolist()], size=[r, 0, 0],
                                   rgba=[0.75, 0.75, 0.78, 1.0])
                    g.contype = g.conaffinity = 0
                    g.group = 1
            walk(child)

    walk(base)


def build_twin_model(robot: RobotModel | None = None, scene: Scene | None = None, *,
                     support_friction: SupportFriction = "static",
                     timestep_s: float = TIMESTEP_S,
                     params: TwinParams | None = None,
                     plate_contact: PlateContact = "box",
                     kinetic_friction: KineticFriction = "solver",
                     ee_payload_kg: float = 0.0) -> TwinModel:
    """Compile :func:`build_twin_spec` and resolve the index maps (same arguments), then hang
    ``ee_payload_kg`` [kg] on the end effector (:meth:`TwinModel.hang_ee_payload`;
    :func:`ctcs.loads.ee_payload_kg_for` gives a task's)."""
    robot = robot if robot is not None else load_robot()
    scene = scene if scene is not None else load_scene()
    p = params if params is not None else TwinParams()
    spec = build_twin_spec(robot, scene, support_friction=support_friction,
                           timestep_s=timestep_s, params=p, plate_contact=plate_contact,
                           kinetic_friction=kinetic_friction)
    m = spec.compile()
    O = mujoco.mjtObj

    def oid(kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(m, kind, name)
        if i < 0:
            raise TwinBuildError(f"compiled twin lacks {kind.name} '{name}'")
        return int(i)

    def ro(a) -> np.ndarray:
        arr = np.array(a, dtype=int)
        arr.setflags(write=False)
        return arr

    names = robot.joint_order.actuated
    root = oid(O.mjOBJ_JOINT, ROOT_JOINT)
    jids = [oid(O.mjOBJ_JOINT, n) for n in names]
    qadr = [int(m.jnt_qposadr[j]) for j in jids]
    dadr = [int(m.jnt_dofadr[j]) for j in jids]
    # The conventions module assumes Pinocchio's layout: base first, then the tree order.
    pin_qadr = [robot.q_index(n) for n in names]
    pin_vadr = [robot.v_index(n) for n in names]
    if (m.nq, m.nv) != (robot.nq, robot.nv) or m.jnt_qposadr[root] != 0 or m.jnt_dofadr[root] != 0 \
            or qadr != pin_qadr or dadr != pin_vadr:
        raise TwinBuildError("MuJoCo joint layout differs from Pinocchio's tree order")
    body_ipos_ee = m.body_ipos[oid(O.mjOBJ_BODY, EE_FRAME)]
    if np.any(body_ipos_ee != 0):
        raise TwinBuildError("the ee body must have its inertial frame at its origin")
    slices = {}
    for k in range(m.nsensor):
        adr, dim = int(m.sensor_adr[k]), int(m.sensor_dim[k])
        slices[mujoco.mj_id2name(m, O.mjOBJ_SENSOR, k)] = slice(adr, adr + dim)
    feet = robot.description.foot_frames
    frames = (BASE_FRAME, *feet, EE_FRAME, PLATE_FACE_FRAME, PLATE_EDGE_FRAME, PLATE_LINK, IMU_LINK)
    tm = TwinModel(
        model=m,
        support_friction=support_friction,
        joint_names=tuple(names),
        base_qpos_adr=int(m.jnt_qposadr[root]),
        base_qvel_adr=int(m.jnt_dofadr[root]),
        joint_ids=ro(jids),
        joint_qpos_adr=ro(qadr),
        joint_dof_adr=ro(dadr),
        actuator_ids=ro([oid(O.mjOBJ_ACTUATOR, f"{n}_motor") for n in names]),
        torque_limit_Nm=np.array([robot.model.effortLimit[v] for v in pin_vadr]),
        foot_names=tuple(feet),  # type: ignore[arg-type]
        foot_body_ids=ro([oid(O.mjOBJ_BODY, f) for f in feet]),
        foot_geom_ids=ro([oid(O.mjOBJ_GEOM, f"{f}_sphere") for f in feet]),
        foot_site_ids=ro([oid(O.mjOBJ_SITE, f"{f}_site") for f in feet]),
        base_body_id=oid(O.mjOBJ_BODY, robot.description.base_link),
        trunk_geom_id=oid(O.mjOBJ_GEOM, "trunk"),
        plate_geom_id=oid(O.mjOBJ_GEOM, "plate"),
        ee_body_id=oid(O.mjOBJ_BODY, EE_FRAME),
        ee_site_id=oid(O.mjOBJ_SITE, "ee_site"),
        imu_site_id=oid(O.mjOBJ_SITE, "imu_site"),
        ground_geom_id=oid(O.mjOBJ_GEOM, "ground"),
        surface_geom_ids=MappingProxyType(
            {s.name: oid(O.mjOBJ_GEOM, f"surface_{s.name}") for s in scene.surfaces}),
        sensor_slices=MappingProxyType(slices),
        frame_body_ids=MappingProxyType({f: oid(O.mjOBJ_BODY, f) for f in frames}),
        plate_contact=plate_contact,
        plate_contact_geom_id=oid(O.mjOBJ_GEOM, {"box": "plate", "by_surface": "plate_face_pad"}.get(
            plate_contact, "plate_pad")),
        plate_contact_geom_ids=tuple(oid(O.mjOBJ_GEOM, g) for g in {
            "box": ("plate",), "by_surface": ("plate", "plate_face_pad", "plate_edge_pad")}.get(
                plate_contact, ("plate_pad",))),
        explicit_friction_mu=MappingProxyType(
            {oid(O.mjOBJ_GEOM, f"surface_{s.name}"): float(s.mu_kinetic) for s in scene.surfaces}
            if kinetic_friction == "explicit" else {}),
        explicit_friction_slip_reg_mps=p.explicit_friction_slip_reg_mps,
        ee_payload_body_id=oid(O.mjOBJ_BODY, EE_PAYLOAD_BODY),
        ee_payload_geom_id=oid(O.mjOBJ_GEOM, EE_PAYLOAD_BODY),
        ee_payload_radius_m=p.ee_payload_radius_m,
        link_box_geom_ids=tuple(
            k for k in range(m.ngeom)
            if "_link_box_" in (mujoco.mj_id2name(m, O.mjOBJ_GEOM, k) or "")),
    )
    tm.torque_limit_Nm.setflags(write=False)
    tm.hang_ee_payload(ee_payload_kg)
    log.info("twin compiled: nq=%d nv=%d nu=%d nbody=%d ngeom=%d, dt=%.4g s, support friction %s",
             m.nq, m.nv, m.nu, m.nbody, m.ngeom, m.opt.timestep, support_friction)
    return tm
