"""The Go2 numbers every other module needs, read from example-robot-data's URDF through Pinocchio.

Nothing here is typed in by hand: masses, inertias, hip offsets, link lengths and limits come from
the URDF and the SRDF `standing` pose, so the planner, the controller and the MJCF agree.

`python -m locojump.assets.go2` stores them next to the MJCF (go2_description.json), and
`go2_description()` reads that file, so simulation and control need neither Pinocchio nor
example-robot-data at run time (the GPU machines have neither); a test checks the file against
Pinocchio.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import numpy as np

from locojump import JOINT_NAMES, LEG_NAMES
from locojump.assets.paths import GO2_RESOURCE_DIR, go2_srdf_path, go2_urdf_path

DESCRIPTION_FILE = GO2_RESOURCE_DIR / "go2_description.json"

FOOT_RADIUS = 0.022  # the foot collision sphere of the Go2 (the URDF's foot mesh is a 22 mm ball)
GRAVITY = 9.81


@dataclass(frozen=True)
class Go2Description:
    """Kinematic and inertial parameters of the Go2, legs in order FL, FR, RL, RR."""

    mass: float                      # total mass, kg (rotors and feet included)
    com_inertia_stand: np.ndarray    # [3,3] composite inertia about the COM at the standing pose (ccrba)
    com_offset_stand: np.ndarray     # [3] COM position in the base frame at the standing pose
    hip_offsets: np.ndarray          # [4,3] hip (abduction) joint position in the base frame
    thigh_offsets: np.ndarray        # [4,3] thigh joint position in the hip frame (lateral offset)
    thigh_length: float              # thigh joint to knee, m
    calf_length: float               # knee to foot centre, m
    foot_radius: float
    torque_limits: np.ndarray        # [12] N*m
    velocity_limits: np.ndarray      # [12] rad/s
    joint_lower: np.ndarray          # [12] rad
    joint_upper: np.ndarray          # [12] rad
    stand_joint_pos: np.ndarray      # [12] SRDF standing pose
    stand_base_height: float         # base z of the SRDF standing pose (0.335 m; the feet then clear z=0 by <1 mm)
    stand_com_height: float          # COM z above the ground z=0 at the SRDF standing pose
    stand_foot_pos_base: np.ndarray  # [4,3] foot centres in the base frame at the standing pose
    # [4] largest vertical foot force each leg holds at the standing pose with no joint over its
    # torque limit: min_j tau_max,j / |J_zj| (Pinocchio's world-aligned foot Jacobian)
    stand_foot_force_limit: np.ndarray
    leg_names: tuple[str, ...] = LEG_NAMES
    joint_names: tuple[str, ...] = JOINT_NAMES


def load_pinocchio_go2():
    """(model, data, standing q) of the Go2 with a free-flyer base, as Pinocchio builds it."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(go2_urdf_path()), pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, str(go2_srdf_path()))
    return model, model.createData(), model.referenceConfigurations["standing"].copy()


def to_json(desc: Go2Description) -> str:
    data = {f.name: np.asarray(getattr(desc, f.name)).tolist() for f in fields(desc)}
    return json.dumps(data, indent=1) + "\n"


def from_json(text: str) -> Go2Description:
    data = json.loads(text)
    kwargs = {}
    for f in fields(Go2Description):
        value = data[f.name]
        if f.name in ("leg_names", "joint_names"):
            kwargs[f.name] = tuple(value)
        elif isinstance(value, list):
            kwargs[f.name] = np.asarray(value, dtype=float)
        else:
            kwargs[f.name] = float(value)
    return Go2Description(**kwargs)


@lru_cache(maxsize=1)
def go2_description(path: Path | None = None) -> Go2Description:
    """The stored description (see the module docstring), or Pinocchio's when none is stored."""
    path = DESCRIPTION_FILE if path is None else Path(path)
    if path.is_file():
        return from_json(path.read_text())
    return compute_go2_description()


def compute_go2_description() -> Go2Description:
    """Read everything from the URDF/SRDF with Pinocchio."""
    import pinocchio as pin

    model, data, q_stand = load_pinocchio_go2()
    joint_ids = [model.getJointId(n) for n in JOINT_NAMES]
    idx_q = np.array([model.joints[j].idx_q for j in joint_ids])
    idx_v = np.array([model.joints[j].idx_v for j in joint_ids])

    pin.framesForwardKinematics(model, data, q_stand)
    pin.ccrba(model, data, q_stand, np.zeros(model.nv))
    com = pin.centerOfMass(model, data, q_stand)
    inertia = data.Ig.inertia.copy()  # spatial inertia about the COM, world-aligned axes

    base = data.oMi[model.getJointId("root_joint")]
    foot_world = np.stack([data.oMf[model.getFrameId(f"{leg}_foot")].translation for leg in LEG_NAMES])
    foot_base = (foot_world - base.translation) @ base.rotation

    hip_ids = joint_ids[0::3]
    thigh_ids = joint_ids[1::3]
    calf_ids = joint_ids[2::3]
    hip_offsets = np.stack([model.jointPlacements[j].translation for j in hip_ids])
    thigh_offsets = np.stack([model.jointPlacements[j].translation for j in thigh_ids])
    knee = model.jointPlacements[calf_ids[0]].translation
    foot = model.frames[model.getFrameId("FL_foot")].placement.translation
    pin.computeJointJacobians(model, data, q_stand)
    force_limit = np.zeros(4)
    for i, leg in enumerate(LEG_NAMES):
        jac = pin.getFrameJacobian(model, data, model.getFrameId(f"{leg}_foot"), pin.LOCAL_WORLD_ALIGNED)
        jz = np.abs(jac[2, idx_v[3 * i:3 * i + 3]])
        tau = model.effortLimit[idx_v[3 * i:3 * i + 3]]
        force_limit[i] = float(np.min(np.where(jz > 1e-9, tau / np.maximum(jz, 1e-12), np.inf)))
    return Go2Description(
        mass=float(sum(i.mass for i in model.inertias)),
        com_inertia_stand=inertia,
        com_offset_stand=(com - base.translation) @ base.rotation,
        hip_offsets=hip_offsets,
        thigh_offsets=thigh_offsets,
        thigh_length=float(-knee[2]),
        calf_length=float(-foot[2]),
        foot_radius=FOOT_RADIUS,
        torque_limits=model.effortLimit[idx_v].copy(),
        velocity_limits=model.velocityLimit[idx_v].copy(),
        joint_lower=model.lowerPositionLimit[idx_q].copy(),
        joint_upper=model.upperPositionLimit[idx_q].copy(),
        stand_joint_pos=q_stand[idx_q].copy(),
        stand_base_height=float(q_stand[2]),
        stand_com_height=float(com[2]),
        stand_foot_pos_base=foot_base,
        stand_foot_force_limit=force_limit,
    )
