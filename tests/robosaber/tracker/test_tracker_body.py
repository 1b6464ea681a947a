"""Humanoid MJCF: structure, masses, hand-mass scaling, saber geometry, standing stability."""

import mujoco
import numpy as np
import pytest

from robosaber.errors import InputError
from robosaber.motion.types import REFERENCE_HEIGHT_M
from robosaber.tracker.body import BODY_NAMES, BodyParams, SimConfig, build_model, ids, set_hand_mass_scale, total_mass


def test_structure_and_mass():
    m = build_model()
    assert m.nbody == 25  # world + 24
    assert [m.body(i).name for i in range(1, 25)] == list(BODY_NAMES)
    assert m.nu == 69 and m.nq == 76 and m.nv == 75
    assert 73.0 < total_mass(m) < 75.5
    assert np.all(m.jnt_limited[1:])
    # every actuator is a PD position servo with a torque limit
    assert np.all(m.actuator_gainprm[:, 0] > 0) and np.all(m.actuator_forcerange[:, 1] > 0)


def test_head_height_and_scaling():
    for h in (REFERENCE_HEIGHT_M, 1.8):
        m = build_model(BodyParams(height_m=h))
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        head = d.site_xpos[ids(m)["track_sites"][0]]
        assert head[2] == pytest.approx(h, abs=1e-3)
    m18 = build_model(BodyParams(height_m=1.8))
    assert total_mass(m18) == pytest.approx(total_mass(build_model()) * (1.8 / REFERENCE_HEIGHT_M) ** 3, rel=1e-4)


def test_hand_mass_scale():
    base = build_model()
    heavy = build_model(BodyParams(hand_mass_scale=20.0))
    h = [mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, n) for n in ("L_Hand", "R_Hand")]
    np.testing.assert_allclose(heavy.body_mass[h], 20 * base.body_mass[h], rtol=1e-6)
    assert heavy.body_mass[h][0] == pytest.approx(3.2, abs=0.01)
    edited = build_model()
    set_hand_mass_scale(edited, BodyParams(), 20.0)
    np.testing.assert_allclose(edited.body_mass, heavy.body_mass, rtol=1e-6)
    np.testing.assert_allclose(edited.body_inertia, heavy.body_inertia, rtol=1e-5)


def test_saber_sites_and_blade():
    p = BodyParams(saber_length_m=1.2)
    m = build_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for site, side in (("left_saber", 1.0), ("right_saber", -1.0)):
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{site}_blade")
        r = d.site_xmat[sid].reshape(3, 3)
        np.testing.assert_allclose(r[:, 0], [0, side, 0], atol=1e-9)  # blade along the fingers (T-pose)
        np.testing.assert_allclose(r[:, 2], [1, 0, 0], atol=1e-9)  # thumb forward, palm down
        assert m.geom_contype[gid] == 0 and m.geom_conaffinity[gid] == 0
        tip_expected = d.site_xpos[sid] + r[:, 0] * 1.2
        np.testing.assert_allclose(d.geom_xpos[gid] + r[:, 0] * 0.6, tip_expected, atol=1e-5)


def test_stands_under_pd_hold():
    m = build_model()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(int(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    head = d.site_xpos[ids(m)["track_sites"][0]]
    assert head[2] > 1.4


def test_bad_params():
    with pytest.raises(InputError):
        BodyParams(height_m=0.1)
    with pytest.raises(InputError):
        BodyParams(hand_mass_scale=0.0)
    with pytest.raises(InputError):
        SimConfig(timestep_s=0.007, control_hz=30)
