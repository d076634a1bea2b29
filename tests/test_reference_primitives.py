"""Pronk (eq. 3-4), trot and stand primitives against independent math."""

import numpy as np
import pytest

from locojump.assets.go2_description import go2_description
from locojump.reference.pronk import PronkParams, plan_pronk, pronk
from locojump.reference.srb import planning_model_from_go2
from locojump.reference.trot import (
    DIAGONAL_A,
    DIAGONAL_B,
    TrotParams,
    duration_ending_on_four_feet,
    stand,
    trot,
    trot_contacts,
)

M = planning_model_from_go2()
P0 = np.array([0.0, 0.0, M.stance_height])


def test_planning_model_from_go2():
    d = go2_description()
    assert M.mass == pytest.approx(d.mass) and M.stance_height == pytest.approx(d.stand_com_height)
    assert np.all(M.f_max > 0) and np.allclose(M.f_max, M.f_max[0])
    assert M.z_min < M.stance_height < M.z_max
    full = planning_model_from_go2(force_fraction=1.0)
    assert np.allclose(M.f_max, 0.8 * full.f_max)
    assert M.f_max_total > M.mass * M.gravity   # the legs can hold the robot up


def _numeric_stance(v0, params, n=20000):
    """Independent forward-Euler (midpoint) integration of eq. (4) with gravity subtracted."""
    T = params.stance_time
    h = T / n
    z, vz = P0[2], v0[2]
    for k in range(n):
        t = (k + 0.5) * h
        a = (params.beta + params.gamma * t / T) * M.f_max_total / M.mass - M.gravity
        z += vz * h + 0.5 * a * h * h
        vz += a * h
    return z, vz


@pytest.mark.parametrize("d,h,vx", [(0.4, 0.0, 0.6), (0.6, 0.1, 1.0), (0.3, 0.05, 0.45)])
def test_pronk_matches_eq4_and_lands_on_target(d, h, vx):
    # a 10 cm step-up needs a steeper eq. (4) ramp than the gentle default (the builder picks one)
    params = PronkParams() if h < 0.08 else PronkParams(beta=0.03, gamma=0.72, stance_time=0.30)
    v0 = np.array([vx, 0.0, 0.0])
    z_num, vz_num = _numeric_stance(v0, params)
    plan0 = plan_pronk(P0, v0, np.array([d, 0.0, P0[2]]), M, params)
    assert plan0.p_lo[2] == pytest.approx(z_num, abs=1e-6)
    assert plan0.v_lo[2] == pytest.approx(vz_num, abs=1e-6)
    target = np.array([d, 0.0, plan0.p_lo[2] + h])
    seg = pronk(P0, v0, target, M, params, dt=0.002)
    plan = seg.plan
    # independent projectile: from the lift-off state, where is the COM when it comes down to target z?
    vz, z = plan.v_lo[2], plan.p_lo[2]
    t_fl = (vz + np.sqrt(vz**2 - 2 * M.gravity * (target[2] - z))) / M.gravity
    x_td = plan.p_lo[0] + plan.v_lo[0] * t_fl
    assert abs(x_td - d) < 5e-3 and abs(plan.p_lo[1] + plan.v_lo[1] * t_fl) < 5e-3
    p_end, v_end = seg.end_state
    assert np.abs(p_end - target).max() < 5e-3
    assert v_end[2] < 0
    # sampled arrays: stance contacts then flight; acceleration in flight is -g
    st = seg.t < plan.t_lo
    assert seg.contact[st].all() and not seg.contact[~st].any()
    assert np.allclose(seg.acc[~st], [0, 0, -M.gravity])
    assert np.isfinite(seg.pos).all() and np.isfinite(seg.vel).all()
    # the stance vertical acceleration is eq. (4) minus g
    a4 = (params.beta + params.gamma * seg.t[st] / plan.t_lo) * M.f_max_total / M.mass - M.gravity
    assert np.allclose(seg.acc[st, 2], a4)


@pytest.mark.parametrize("target,v0,what", [
    (np.array([0.6, 0.0, M.stance_height]), np.zeros(3), "friction"),           # from rest: too far
    (np.array([0.4, 0.0, M.stance_height + 0.5]), np.array([0.6, 0, 0]), "apex"),  # too high
])
def test_unreachable_raises_with_range(target, v0, what):
    with pytest.raises(ValueError) as e:
        plan_pronk(P0, v0, target, M)
    msg = str(e.value)
    assert what in msg and "Reachable touchdown heights" in msg
    if what == "friction":
        assert "forward distances [" in msg


def test_not_enough_impulse_and_reach():
    with pytest.raises(ValueError, match="not enough impulse"):
        plan_pronk(P0, np.zeros(3), P0, M, PronkParams(beta=0.1, gamma=0.0))
    with pytest.raises(ValueError, match="reach"):
        plan_pronk(P0, np.zeros(3), P0, M, PronkParams(beta=0.3, gamma=0.3))
    with pytest.raises(ValueError):
        PronkParams(beta=-0.1)


def test_trot_trapezoid_and_diagonal_contacts():
    seg = trot([0.0, 0.0, M.stance_height], 0.0, 1.0, 0.5, 2.0, dt=0.002)
    a = np.diff(seg.vel[:, 0]) / 0.002
    tm = 0.5 * (seg.t[1:] + seg.t[:-1])
    t1, t3 = 1.0 / 1.5, 2.0 - 0.5 / 1.5
    ramp_up, ramp_down, cruise = tm < t1 - 0.01, tm > t3 + 0.01, (tm > t1 + 0.01) & (tm < t3 - 0.01)
    assert np.allclose(a[ramp_up], 1.5) and np.allclose(a[ramp_down], -1.5) and np.allclose(a[cruise], 0.0)
    assert np.allclose(seg.vel[1:][cruise, 0], 1.0)
    assert np.allclose(seg.vel[:, 1:], 0) and np.allclose(seg.pos[:, 1:], [0.0, M.stance_height])
    _, v_end = seg.end_state
    assert v_end[0] == pytest.approx(0.5)
    # position is the integral of velocity
    assert np.allclose(np.diff(seg.pos[:, 0]), 0.5 * (seg.vel[1:, 0] + seg.vel[:-1, 0]) * 0.002, atol=1e-6)
    for c in seg.contact:
        for pair in (DIAGONAL_A, DIAGONAL_B):
            assert c[pair].all() or not c[pair].any()
        assert c.any()
    assert (seg.contact == DIAGONAL_A).all(1).any() and (seg.contact == DIAGONAL_B).all(1).any()
    with pytest.raises(ValueError, match="at least"):
        trot([0, 0, 0.3], 0.0, 2.0, 0.0, 1.0)


def test_trot_gait_clock_and_ending_on_four_feet():
    params = TrotParams()
    overlap, half = (params.duty - 0.5) * params.period, 0.5 * params.period
    t = np.arange(0.0, 1.0, 0.002)
    for clock in (0.0, 0.1, 0.34):
        seg = trot([0.0, 0.0, M.stance_height], 0.5, 0.5, 0.5, 1.0, params, dt=0.002, clock_start=clock)
        assert np.array_equal(seg.evaluate(t)[3], trot_contacts(t + clock, params))
        for wanted in (0.0, 0.03, 0.5, 1.01):
            d = duration_ending_on_four_feet(wanted, params, clock)
            assert d >= wanted - 1e-12 and d < wanted + half + 1e-9   # the shortest such trot
            # the end is the end of an overlap: four feet down just before, one pair lifting just after
            end = clock + d
            assert np.mod(end - overlap + 1e-9, half) < 1e-6
            assert trot_contacts(np.array([end - 0.001]), params).all()
            assert trot_contacts(np.array([end + 0.001]), params).sum() == 2


def test_stand_holds():
    seg = stand([0.3, 0.0, 0.3], 0.5)
    assert np.allclose(seg.pos, [0.3, 0.0, 0.3]) and not seg.vel.any() and seg.contact.all()
    assert len(seg.t) == 250


def test_pronk_restep_lifts_the_given_legs_at_the_start_of_the_stance():
    """`restep_legs` swing for the first `restep_time` of the stance and then stand; the motion is the
    plain jump's (eq. (4) with all four phi_i) and a restep beyond half the stance is refused."""
    v0, target = np.array([1.0, 0.0, 0.0]), np.array([0.6, 0.0, 0.40])
    plain = pronk(P0, v0, target, M, dt=0.002)
    legs = np.array([False, True, True, False])
    seg = pronk(P0, v0, target, M, dt=0.002, restep_legs=legs, restep_time=0.1)
    assert np.array_equal(seg.pos, plain.pos) and np.array_equal(seg.acc, plain.acc)
    stepping = seg.t < 0.1
    stance = seg.t < seg.plan.t_lo
    assert not seg.contact[stepping][:, legs].any() and seg.contact[stepping][:, ~legs].all()
    assert seg.contact[stance & ~stepping].all() and not seg.contact[~stance].any()
    assert seg.target["restep_legs"] == legs.tolist() and seg.target["restep_time"] == 0.1
    with pytest.raises(ValueError, match=r"restep_time must be in \(0, t_LO/2"):
        pronk(P0, v0, target, M, restep_legs=legs, restep_time=0.2)


def test_trot_crouch_is_smooth_and_ends_lower_at_rest_vertically():
    seg = trot([0.0, 0.0, M.stance_height], 0.8, 0.8, 0.8, 1.0, dt=0.002, crouch=0.04, crouch_time=0.4)
    z, vz, az = seg.pos[:, 2], seg.vel[:, 2], seg.acc[:, 2]
    before = seg.t < 0.6 - 1e-9
    assert np.allclose(z[before], M.stance_height) and np.allclose(vz[before], 0.0)
    p_end, v_end = seg.end_state
    assert p_end[2] == pytest.approx(M.stance_height - 0.04) and v_end[2] == pytest.approx(0.0, abs=1e-12)
    assert seg.evaluate(np.array([1.0]))[2][0, 2] == pytest.approx(0.0, abs=1e-9)   # and no acceleration
    # v and a are the derivatives of p and v (trapezoidal rule), and z only goes down
    assert np.allclose(np.diff(z), 0.5 * (vz[1:] + vz[:-1]) * 0.002, atol=1e-7)
    assert np.allclose(np.diff(vz), 0.5 * (az[1:] + az[:-1]) * 0.002, atol=1e-6)
    assert (np.diff(z) <= 1e-12).all()
    assert seg.target["crouch"] == 0.04
    with pytest.raises(ValueError, match="crouch time"):
        trot([0, 0, 0.3], 0.8, 0.8, 0.8, 1.0, crouch=0.04, crouch_time=1.5)
    with pytest.raises(ValueError, match="crouch depth"):
        trot([0, 0, 0.3], 0.8, 0.8, 0.8, 1.0, crouch=-0.01, crouch_time=0.3)


@pytest.mark.parametrize("behind", [0.0, 0.11, 0.2, 0.3])
def test_reach_height_matches_pinocchio(behind):
    """A leg with its knee at the extension limit and its foot `behind` m behind the thigh joint: with the
    base level, the COM (at its standing-pose offset) stands reach_height above the ground it touches."""
    import pinocchio as pin

    from locojump import JOINT_NAMES
    from locojump.assets.go2_description import load_pinocchio_go2

    d = go2_description()
    model, data, q = load_pinocchio_go2()
    q[:3], q[3:7] = 0.0, [0.0, 0.0, 0.0, 1.0]
    calf = model.joints[model.getJointId("FL_calf_joint")].idx_q
    thigh = model.joints[model.getJointId("FL_thigh_joint")].idx_q
    for name in JOINT_NAMES:   # the other legs do not matter; keep the hip straight
        if name.startswith("FL_hip"):
            q[model.joints[model.getJointId(name)].idx_q] = 0.0
    q[calf] = d.joint_upper[2]
    foot, thigh_frame = model.getFrameId("FL_foot"), model.getJointId("FL_thigh_joint")

    def foot_minus_thigh(angle):
        q[thigh] = angle
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        return data.oMf[foot].translation - data.oMi[thigh_frame].translation

    lo, hi = -1.5, 1.5    # thigh angle: the foot moves back as it grows; bisect on its x offset
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if foot_minus_thigh(mid)[0] > -behind else (lo, mid)
    rel = foot_minus_thigh(0.5 * (lo + hi))
    assert rel[0] == pytest.approx(-behind, abs=1e-9)
    thigh_z = data.oMi[thigh_frame].translation[2]
    com_above_ground = d.com_offset_stand[2] - (thigh_z + rel[2]) + d.foot_radius
    assert M.reach_height(behind) == pytest.approx(com_above_ground, abs=1e-6)
