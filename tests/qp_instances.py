"""Random stance-force QP instances, shared by the QP tests and the QP benchmarks (one generator each, so a
benchmark measures the problems the tests check).

`centroidal_instances`: a generic single rigid body near a Go2 stance, no torque rows. `stance_instances`:
the Go2 itself (kinematics, torque limits), with joint-torque rows and the controller's constants.
`stance_sequence`: consecutive sets of those, each a small random step from the last (a control loop, for
the warm start).
"""

from __future__ import annotations

from collections.abc import Iterator

import torch

from locojump.assets import go2_description
from locojump.controllers.centroidal_qp import CentroidalQPParams, StanceProblem, TorqueRows, torque_map_from_blocks
from locojump.controllers.kinematics import Go2LegKinematics
from locojump.controllers.rotations import rpy_to_matrix

D64 = torch.float64

SRB_MASS = 15.0
SRB_INERTIA = torch.diag(torch.tensor([0.1, 0.25, 0.3], dtype=D64))
NOMINAL_FEET = torch.tensor(  # FL, FR, RL, RR feet relative to the COM of a standing Go2
    [[0.19, 0.14, -0.28], [0.19, -0.14, -0.28], [-0.19, 0.14, -0.28], [-0.19, -0.14, -0.28]],
    dtype=D64,
)

DESC = go2_description()
MASS = float(DESC.mass)
MU = 0.6
F_MIN = 10.0
F_MAX = (90.0, 110.0, 130.0, 150.0)  # per leg, so that f_max binds at different loads
WEIGHTS = (1.0, 1.0, 10.0, 100.0, 30.0, 1.0)  # the controller's (ControllerConfig.qp_weights)
REG = 1e-4
STANCE_CONSTANTS = dict(mass=MASS, mu=MU, f_min=F_MIN, f_max=F_MAX, weights=WEIGHTS, reg=REG)
"""The constants of `stance_instances`' problems, as FusedStanceQP takes them."""
TORQUE_MAX = torch.tensor(DESC.torque_limits, dtype=D64)  # (23.7, 23.7, 45.43) per leg


def centroidal_instances(B: int, seed: int) -> dict:
    """Feet around a Go2 stance, random contact patterns (swing legs and flight phases included), base
    orientations, per-leg f_max and desired accelerations up to the CAJun clips, so that friction and
    force bounds are often active."""
    gen = torch.Generator().manual_seed(seed)

    def U(*shape):
        return torch.rand(*shape, generator=gen, dtype=D64)

    feet = NOMINAL_FEET + (U(B, 4, 3) - 0.5) * torch.tensor([0.12, 0.1, 0.1], dtype=D64)
    contact = U(B, 4) < 0.7
    lo = torch.tensor([-30.0, -30.0, -10.0, -20.0, -20.0, -20.0], dtype=D64)
    hi = torch.tensor([30.0, 30.0, 30.0, 20.0, 20.0, 20.0], dtype=D64)
    acc = lo + (hi - lo) * U(B, 6)
    acc[: B // 4] *= 0.2
    R = rpy_to_matrix((U(B, 3) - 0.5) * torch.tensor([0.4, 0.4, 6.28], dtype=D64))
    return dict(
        problem=StanceProblem(feet, contact, acc, R @ SRB_INERTIA @ R.mT),
        params=CentroidalQPParams(mass=SRB_MASS, mu=0.6, f_min=10.0, f_max=80.0 + 70.0 * U(B, 4)),
    )


def stance_instances(B: int, seed: int) -> dict:
    """Random Go2 stance problems with joint-torque rows.

    Joint angles around the SRDF standing pose and base orientations give the feet (through the leg
    kinematics) and the torque-map blocks -J_leg^T R^T. The torque bounds are the motor limits scaled
    down (a joint at speed, see limits.available_torque) minus a random bias torque, so that the torque
    rows bind on a good fraction of the legs; each leg's bounds are then widened just enough that
    f = (0, 0, f_min) stays strictly feasible, so every instance is feasible. Contact patterns include
    swing legs, trot pairs, three-leg stances and flight; desired accelerations go up to the CAJun clips
    (a quarter of them small).
    """
    return instances_from_draws(stance_draws(B, torch.Generator().manual_seed(seed)))


ACC_LO = torch.tensor([-30.0, -30.0, -10.0, -20.0, -20.0, -20.0], dtype=D64)
ACC_HI = torch.tensor([30.0, 30.0, 40.0, 20.0, 20.0, 20.0], dtype=D64)


def stance_draws(B: int, gen: torch.Generator) -> dict:
    """The random quantities behind `stance_instances`: joint angles q [B,4,3], base rpy [B,3], contact
    [B,4], desired accelerations acc [B,6], torque-limit fractions frac and bias torques bias [B,12]."""

    def U(*shape):
        return torch.rand(*shape, generator=gen, dtype=D64)

    q = torch.tensor(DESC.stand_joint_pos, dtype=D64).view(4, 3) + (U(B, 4, 3) - 0.5) * torch.tensor(
        [0.3, 0.8, 0.8], dtype=D64)
    rpy = (U(B, 3) - 0.5) * torch.tensor([0.5, 0.5, 6.28], dtype=D64)
    pattern = torch.randint(0, 5, (B,), generator=gen)
    contact = U(B, 4) < 0.7
    trot = torch.tensor([[True, False, False, True], [False, True, True, False]])
    contact[pattern == 1] = trot[torch.randint(0, 2, (int((pattern == 1).sum()),), generator=gen)]
    contact[pattern == 2] = True
    contact[::97] = False  # flight
    acc = ACC_LO + (ACC_HI - ACC_LO) * U(B, 6)
    acc[: B // 4] *= 0.2
    frac = 0.35 + 0.65 * U(B, 12)
    bias = (U(B, 12) - 0.5) * torch.tensor([6.0, 6.0, 12.0], dtype=D64).repeat(4)
    return dict(q=q, rpy=rpy, contact=contact, acc=acc, frac=frac, bias=bias)


def instances_from_draws(d: dict) -> dict:
    """A `stance_instances` set from its random quantities (`stance_draws`)."""
    kin = Go2LegKinematics(DESC, dtype=D64)
    q, B = d["q"], d["q"].shape[0]
    R = rpy_to_matrix(d["rpy"])
    com = torch.tensor(DESC.com_offset_stand, dtype=D64)
    feet = torch.einsum("bij,blj->bli", R, kin.fk(q) - com)
    blocks = -kin.jacobian(q).transpose(-1, -2) @ R.transpose(-1, -2).unsqueeze(1)  # [B,4,3,3]
    inertia = R @ torch.tensor(DESC.com_inertia_stand, dtype=D64) @ R.mT
    upper = TORQUE_MAX * d["frac"] - d["bias"]
    lower = -TORQUE_MAX * d["frac"].flip(-1) - d["bias"]
    tau_min_force = torch.einsum("blij,j->bli", blocks, torch.tensor([0.0, 0.0, F_MIN], dtype=D64)).reshape(B, 12)
    upper = torch.maximum(upper, tau_min_force + 1.0)
    lower = torch.minimum(lower, tau_min_force - 1.0)
    return dict(foot_pos_rel=feet, contact=d["contact"].clone(), desired_acc=d["acc"].clone(), inertia_world=inertia,
                torque_map_blocks=blocks, torque_lower=lower, torque_upper=upper)


def stance_sequence(B: int, steps: int, seed: int, drift: float = 1.0,
                    switch_prob: float = 0.01) -> Iterator[dict]:
    """`steps` consecutive sets of B stance problems (made one at a time), each a small random step from the
    one before, as a 500 Hz control loop sees them (`stance_instances`' draws at step 0).

    Per step (drift = 1): joint angles move by ~2 mrad, the base by ~1 mrad, the desired accelerations by
    ~1 % of their range (a random walk kept inside it), the torque envelopes by ~0.3 %, so the active set
    mostly persists and changes where a walk crosses a bound; and with probability `switch_prob` an env's
    leg switches between swing and stance (a touchdown or lift-off)."""
    gen = torch.Generator().manual_seed(seed)
    d = stance_draws(B, gen)
    span = ACC_HI - ACC_LO
    yield instances_from_draws(d)
    for _ in range(steps - 1):
        def N(*shape):
            return torch.randn(*shape, generator=gen, dtype=D64) * drift

        d["q"] = d["q"] + 0.002 * N(B, 4, 3)
        d["rpy"] = d["rpy"] + 0.001 * N(B, 3)
        d["acc"] = torch.minimum(torch.maximum(d["acc"] + 0.01 * span * N(B, 6), ACC_LO), ACC_HI)
        d["frac"] = (d["frac"] + 0.002 * N(B, 12)).clamp(0.35, 1.0)
        d["bias"] = d["bias"] + 0.01 * N(B, 12)
        switch = torch.rand(B, generator=gen) < switch_prob
        leg = torch.randint(0, 4, (B,), generator=gen)
        d["contact"][switch, leg[switch]] = ~d["contact"][switch, leg[switch]]
        yield instances_from_draws(d)


KERNEL_ARGS = ("foot_pos_rel", "contact", "desired_acc", "inertia_world", "torque_map_blocks", "torque_lower",
               "torque_upper")
"""The keys of a `stance_instances` set in the order FusedStanceQP.solve takes them."""


def stance_problem(inst: dict, torque: bool = True) -> StanceProblem:
    """A `stance_instances` set as the torch QP takes it, with its joint-torque rows unless `torque` is False."""
    rows = TorqueRows(torque_map_from_blocks(inst["torque_map_blocks"]), inst["torque_lower"], inst["torque_upper"])
    return StanceProblem(inst["foot_pos_rel"], inst["contact"], inst["desired_acc"], inst["inertia_world"],
                         torque_rows=rows if torque else None)
