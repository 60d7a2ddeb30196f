"""The twin's support-contact options used by the closed loop: the domed pad realises the
point contact at plate_face, and explicit kinetic friction is Coulomb friction against the slip."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ctcs.twin.model import build_twin_model


@pytest.fixture(scope="module")
def wall_start(scene, walking_start):
    """The walking selection (on the wall) as a pressed-in start."""
    task, q, surface = walking_start
    assert surface == "wall"
    return q, scene.surface(surface)


def test_face_pad_apex_is_plate_face(robot, scene, wall_start):
    q, _ = wall_start
    tm = build_twin_model(robot, scene, plate_contact="face_pad")
    d = tm.make_data()
    tm.set_pin_state(d, q)
    mujoco.mj_forward(tm.model, d)
    g = tm.plate_contact_geom_id
    r = tm.model.geom_size[g][0]
    face = tm.frame_body_ids["plate_face"]
    outward = d.xmat[face].reshape(3, 3)[:, 2]           # the frame's z axis
    apex = d.geom_xpos[g] + r * outward
    np.testing.assert_allclose(apex, d.xpos[face], atol=1e-12)
    assert tm.model.geom_contype[tm.plate_geom_id] == 0  # the box is visual only
    # C1 puts plate_face on the wall plane: the pad touches it without penetrating.
    assert robot.frame_position(q, "plate_face") == pytest.approx(d.xpos[face], abs=1e-9)


def test_explicit_friction_opposes_the_slip(robot, scene, wall_start):
    q, wall = wall_start
    tm = build_twin_model(robot, scene, support_friction="kinetic", plate_contact="face_pad",
                          kinetic_friction="explicit")
    sg = tm.surface_geom_ids["wall"]
    assert tm.model.geom_condim[sg] == 1 and tm.explicit_friction_mu[sg] == wall.mu_kinetic
    d = tm.make_data()
    q1 = q.copy()
    q1[0:3] -= 0.001 * wall.normal           # 1 mm into the wall: a normal force
    v = np.zeros(robot.nv)
    v[0] = 0.1                               # sliding along +x (base frame ≈ world here)
    tm.set_pin_state(d, q1, v)
    mujoco.mj_forward(tm.model, d)
    total = tm.apply_explicit_friction(d)
    fn = 0.0
    f6 = np.zeros(6)
    for k in range(d.ncon):
        if sg in (d.contact[k].geom1, d.contact[k].geom2):
            mujoco.mj_contactForce(tm.model, d, k, f6)
            fn += f6[0]
    assert fn > 1.0
    assert total == pytest.approx(wall.mu_kinetic * fn, rel=0.02)   # |v_t| ≫ v_ε: full Coulomb
    # The generalized force on the base's x (world-aligned linear part) opposes the slip.
    assert d.qfrc_applied[0] < 0.0
    with pytest.raises(ValueError, match="kinetic_friction"):
        build_twin_model(robot, scene, support_friction="static", kinetic_friction="explicit")
