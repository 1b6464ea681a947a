"""Balance feedback: its centre of mass against MuJoCo's, its rest point, and a push it must catch."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch

from robosaber.tracker.backends import MuJoCoBackend
from robosaber.tracker.balance import BalanceFeedback, standing_com_offset
from robosaber.tracker.body import BODY_NAMES, BodyParams, SimConfig, build_model, set_hand_mass_scale
from robosaber.tracker.env import EnvConfig, TrackingEnv, with_balance
from robosaber.tracker.motions import swing_motion

CPU = torch.device("cpu")


def _state(m: mujoco.MjModel, d: mujoco.MjData):
    from robosaber.tracker.body import ids

    b = ids(m)["bodies"]
    return (torch.tensor(d.xpos[b][None], dtype=torch.float32),
            torch.tensor(d.xmat[b].reshape(1, -1, 3, 3), dtype=torch.float32))


def test_centre_of_mass_matches_mujoco_for_a_bent_heavy_handed_body():
    params = BodyParams(hand_mass_scale=20.0)
    m = build_model(params.with_(hand_mass_scale=1.0), SimConfig())
    set_hand_mass_scale(m, params.with_(hand_mass_scale=1.0), 20.0)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    d.qpos[7:] = np.clip(rng.normal(0, 0.4, m.nq - 7), m.jnt_range[1:, 0], m.jnt_range[1:, 1])
    d.qpos[3:7] = [np.cos(0.4), 0.0, 0.0, np.sin(0.4)]
    mujoco.mj_forward(m, d)
    bal = BalanceFeedback([m], 1.0, 0.3, 0.3, 30.0, CPU)
    com = bal.com(*_state(m, d))[0].numpy()
    # the obvious sum over MuJoCo's body centres (its subtree_com would keep the unscaled subtree mass)
    want = (m.body_mass[:, None] * d.xipos).sum(0) / m.body_mass.sum()
    np.testing.assert_allclose(com, want, atol=1e-5)
    plain = build_model(BodyParams(), SimConfig())
    dp = mujoco.MjData(plain)
    dp.qpos[:] = d.qpos
    mujoco.mj_forward(plain, dp)
    np.testing.assert_allclose(BalanceFeedback([plain], 1.0, 0.3, 0.3, 30.0, CPU).com(*_state(plain, dp))[0].numpy(),
                               dp.subtree_com[1], atol=1e-5)


@pytest.mark.parametrize("hand_mass_scale", [1.0, 20.0])
def test_standing_still_needs_no_offset(hand_mass_scale):
    base = BodyParams()
    m = build_model(base, SimConfig())
    set_hand_mass_scale(m, base, hand_mass_scale)  # the per-world variant, as the environment makes it
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert 0.0 < standing_com_offset(m) < 0.08  # the COM rests a few cm ahead of the ankles
    bal = BalanceFeedback([m], 1.0, 0.3, 0.3, 30.0, CPU)
    xpos, xmat = _state(m, d)
    bal.reset(torch.tensor([0]), xpos, xmat)
    assert bal.offsets(xpos, xmat).abs().max() < 1e-3  # the left and right hips differ by 0.13 kg


def _pushed(gain: float, vy: float) -> float:
    """Lowest head height (m) in 3 s of a standing body PD-held at its rest pose after a sideways
    shove (the whole body moving at ``vy`` m/s), with the balance feedback at ``gain``."""
    sim = SimConfig()
    m = build_model(BodyParams(), sim)
    be = MuJoCoBackend([m], sim.substeps)
    q0 = torch.tensor(be.datas[0].qpos.copy())[None]
    v = torch.zeros(1, m.nv, dtype=torch.float64)
    v[0, 1] = vy
    be.set_state(torch.tensor([0]), q0, v)
    rest = torch.tensor([[q0[0, m.jnt_qposadr[m.actuator_trnid[i, 0]]] for i in range(m.nu)]], dtype=torch.float32)
    bal = BalanceFeedback([m], gain, 0.3, 0.3, sim.control_hz, CPU)
    st = be.state()
    bal.reset(torch.tensor([0]), st["xpos"].float(), st["xmat"].float())
    low = np.inf
    for _ in range(90):
        st = be.state()
        be.step(rest + bal.offsets(st["xpos"].float(), st["xmat"].float()))
        low = min(low, float(be.state()["site_pos"][0, 0, 2]))
    return low


@pytest.mark.parametrize("vy", [0.6, -0.6])
def test_a_sideways_shove_that_topples_the_plain_body_is_caught(vy):
    assert _pushed(0.0, vy) < 0.5  # on the floor
    assert _pushed(1.0, vy) > 1.4  # still standing


def test_env_applies_it_only_when_configured():
    motion = swing_motion(0.5, seed=1)
    assert EnvConfig().balance_gain == 0.0
    off = TrackingEnv([motion], 1, mode="track")
    default = TrackingEnv([motion], 1, mode="track", cfg=with_balance(EnvConfig()))
    assert off._balance is None and (default._balance.gain, default._balance.deadband_m) == (2.0, 0.05)
    # no dead band, so five steps of a swing already move the body
    on = TrackingEnv([motion], 1, mode="track", cfg=replace(with_balance(EnvConfig()), balance_deadband_m=0.0))
    for env in (off, on):
        for _ in range(5):
            env.step(torch.zeros(1, 69))
    assert not torch.allclose(off.backend.state()["qpos"], on.backend.state()["qpos"])


def test_offsets_follow_the_error_beyond_the_dead_band():
    """Feet moved back by 5 cm put the COM 5 cm ahead of its rest point (less the 1.6 mm the feet's
    own mass takes along): the ankles' pitch targets get gain * (that - dead band), the roll targets
    nothing; moved right, the roll targets (and the hips' the other way) take it; errors inside the
    dead band get nothing."""
    m = build_model(BodyParams(), SimConfig())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    xpos, xmat = _state(m, d)
    bal = BalanceFeedback([m], 2.0, 0.3, 1.0, 30.0, CPU, deadband_m=0.03)
    ankles = [BODY_NAMES.index("L_Ankle"), BODY_NAMES.index("R_Ankle")]
    feet = 2 * (1.20 + 0.25) / float(bal.mass.sum())  # ankle and toe bodies move with the ankles
    for shift, pitch, roll in (((-0.05, 0.0), 0.04, 0.0), ((-0.02, 0.0), 0.0, 0.0), ((0.0, -0.05), 0.0, -0.04)):
        moved = xpos.clone()
        for b in ankles + [a + 1 for a in ankles]:  # each toe follows its ankle in BODY_NAMES
            moved[0, b, 0] += shift[0]
            moved[0, b, 1] += shift[1]
        bal.reset(torch.tensor([0]), moved, xmat)  # at rest: no COM velocity
        off = bal.offsets(moved, xmat)[0]
        pitch, roll = (pitch - 2.0 * feet * 0.05 if pitch else 0.0), (roll + 2.0 * feet * 0.05 if roll else 0.0)
        assert off[bal.pitch].tolist() == pytest.approx([pitch] * 2, abs=1e-3)
        assert off[bal.roll].tolist() == pytest.approx([roll] * 2, abs=1e-3)
        assert off[bal.hip_roll].tolist() == pytest.approx([-roll] * 2, abs=1e-3)
        assert int((off != 0).sum()) == (2 if pitch else 0) + (4 if roll else 0)


def test_a_centre_of_mass_behind_the_ankles_gets_its_own_dead_band_and_gain():
    """Feet moved forward put the COM behind its rest point: with back_deadband_m 0 and back_gain
    4 the pitch targets take 4 * the whole error (negative: the shanks lean forward), while the same
    error ahead still waits out the forward dead band; without the back settings both sides are the
    same."""
    m = build_model(BodyParams(), SimConfig())
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    xpos, xmat = _state(m, d)
    ankles = [BODY_NAMES.index("L_Ankle"), BODY_NAMES.index("R_Ankle")]

    def pitch_for(bal, dx):
        moved = xpos.clone()
        for b in ankles + [a + 1 for a in ankles]:
            moved[0, b, 0] += dx
        bal.reset(torch.tensor([0]), moved, xmat)
        return bal.offsets(moved, xmat)[0][bal.pitch].tolist()

    asym = BalanceFeedback([m], 2.0, 0.3, 1.0, 30.0, CPU, deadband_m=0.05, back_deadband_m=0.0, back_gain=4.0)
    sym = BalanceFeedback([m], 2.0, 0.3, 1.0, 30.0, CPU, deadband_m=0.05)
    feet = 2 * (1.20 + 0.25) / float(asym.mass.sum())
    err = -0.04 * (1 - feet)  # feet 4 cm forward: the COM that far behind, less what the feet carry
    assert pitch_for(asym, 0.04) == pytest.approx([4.0 * err] * 2, abs=1e-3)
    assert pitch_for(sym, 0.04) == pytest.approx([0.0, 0.0], abs=1e-9)  # inside the 5 cm dead band
    assert pitch_for(asym, -0.04) == pytest.approx([0.0, 0.0], abs=1e-9)  # ahead: the forward dead band
    assert pitch_for(asym, -0.08) == pytest.approx([2.0 * (0.08 * (1 - feet) - 0.05)] * 2, abs=1e-3)


def test_heading_of_quat_is_the_body_x_axis_on_the_floor():
    from robosaber.tracker.balance import heading_of_quat

    for yaw in (0.0, 0.7, -2.5, 3.1):
        q = torch.tensor([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)], dtype=torch.float64)
        assert float(heading_of_quat(q)) == pytest.approx(yaw, abs=1e-9)
    # pitched 0.4 rad after the yaw: the x axis on the floor still points along the yaw
    m = build_model(BodyParams(), SimConfig())
    d = mujoco.MjData(m)
    r = np.empty(4)
    mujoco.mju_mulQuat(r, np.array([np.cos(0.35), 0, 0, np.sin(0.35)]), np.array([np.cos(0.2), 0, np.sin(0.2), 0]))
    d.qpos[3:7] = r
    mujoco.mj_kinematics(m, d)
    x = d.xmat[1].reshape(3, 3)[:, 0]
    assert float(heading_of_quat(torch.tensor(r))) == pytest.approx(np.arctan2(x[1], x[0]), abs=1e-9)


def test_heading_feedback_turns_both_hips_by_the_excess_over_the_dead_band():
    m = build_model(BodyParams(), SimConfig())
    d = mujoco.MjData(m)
    hips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{s}_Hip_z") for s in "LR"]
    bal = BalanceFeedback([m], 2.0, 0.3, 0.3, 30.0, CPU, heading_gain=0.5, heading_deadband_rad=0.2, heading_max_rad=0.4)
    plain = BalanceFeedback([m], 2.0, 0.3, 0.3, 30.0, CPU)
    for yaw, ref, want in ((0.5, 0.0, 0.15), (0.1, 0.0, 0.0), (-0.6, 0.0, -0.2), (3.1, -3.1, 0.0), (2.0, 0.0, 0.4)):
        d.qpos[3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        mujoco.mj_kinematics(m, d)
        xpos, xmat = _state(m, d)
        bal.reset(torch.tensor([0]), xpos, xmat)
        plain.reset(torch.tensor([0]), xpos, xmat)
        ref_t = torch.tensor([ref])
        out = bal.offsets(xpos, xmat, ref_t)
        np.testing.assert_allclose(out[0, hips].numpy(), [want, want], atol=1e-5)
        # the rest of the feedback is unchanged, and without a reference heading there is no yaw term
        others = [i for i in range(m.nu) if i not in hips]
        np.testing.assert_allclose(out[0, others].numpy(), plain.offsets(xpos, xmat, ref_t)[0, others].numpy(), atol=1e-6)
        bal.reset(torch.tensor([0]), xpos, xmat)
        assert float(bal.offsets(xpos, xmat)[0, hips].abs().max()) == 0.0


def test_heading_feedback_is_part_of_the_balance_settings_and_off_with_them():
    from robosaber.tracker.env import BALANCE_SETTINGS

    assert BALANCE_SETTINGS["balance_heading_gain"] > 0
    on = TrackingEnv([swing_motion(0.5, seed=1)], 1, mode="track", cfg=with_balance(EnvConfig()))
    assert on._balance is not None and on._balance.heading_gain == BALANCE_SETTINGS["balance_heading_gain"]
    off = TrackingEnv([swing_motion(0.5, seed=1)], 1, mode="track", cfg=EnvConfig())
    assert off._balance is None  # no balance feedback, no heading feedback


def test_heading_feedback_fades_out_as_the_pelvis_drops():
    """In a squat a hip's yaw hinge turns the thigh, not the pelvis: the heading offset is in full
    above 0.9 of the standing pelvis height, a third of it at 0.8, none at 0.75 and below."""
    m = build_model(BodyParams(), SimConfig())
    d = mujoco.MjData(m)
    hips = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{s}_Hip_z") for s in "LR"]
    bal = BalanceFeedback([m], 2.0, 0.3, 0.3, 30.0, CPU, heading_gain=0.5, heading_deadband_rad=0.2,
                          heading_max_rad=0.4, heading_full_frac=0.9, heading_off_frac=0.75)
    mujoco.mj_kinematics(m, d)
    z0 = float(d.body("Pelvis").xpos[2])
    for frac, share in ((1.0, 1.0), (0.95, 1.0), (0.8, 1.0 / 3.0), (0.75, 0.0), (0.5, 0.0)):
        d.qpos[:] = m.qpos0
        d.qpos[2] = m.qpos0[2] - (1.0 - frac) * z0
        d.qpos[3:7] = [np.cos(0.25), 0.0, 0.0, np.sin(0.25)]  # heading 0.5 rad off a reference at 0
        mujoco.mj_kinematics(m, d)
        xpos, xmat = _state(m, d)
        bal.reset(torch.tensor([0]), xpos, xmat)
        out = bal.offsets(xpos, xmat, torch.tensor([0.0]))
        np.testing.assert_allclose(out[0, hips].numpy(), [0.15 * share] * 2, atol=1e-5)
    with pytest.raises(ValueError):
        BalanceFeedback([m], 2.0, 0.3, 0.3, 30.0, CPU, heading_full_frac=0.7, heading_off_frac=0.8)
