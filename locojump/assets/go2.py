"""Generate the Go2 MuJoCo model from example-robot-data's URDF.

    python -m locojump.assets.go2 [--out-dir resources/robots/go2] [--foot-friction 0.8] [--check]

MuJoCo cannot load the URDF as it is (``package://`` meshes, no free joint, fixed rotor and foot
links), so we let Pinocchio read it and write the MJCF from Pinocchio's model: Pinocchio merges
every fixed link (the twelve 0.089 kg rotors and the feet) into its moving parent, so the masses
and inertias below are exactly the URDF's and the total stays 16.085 kg.

Collision uses primitives only (meshes make MuJoCo Warp slow and need CCD): foot spheres, a base
box, thigh and calf capsules. Robot geoms collide with the ground and terrain, never with each
other (contype 2 / conaffinity 1 against the ground's contype 1 / conaffinity 2).

Armature is the reflected rotor inertia I_rotor * N^2, with I_rotor the rotor's inertia about its
spin axis from the URDF (0.000111842 kg m^2) and N the gear ratio: 6.33 for hip and thigh (Unitree
GO-M8010-6 actuator); the knee has an extra reduction that the URDF shows through its torque limit
(45.43 / 23.7 N m with the same motor), so N_knee = 6.33 * 45.43 / 23.7 = 12.13. This gives
0.00448 (hip, thigh) and 0.01647 (knee) kg m^2. For comparison, mjlab uses 0.0040 and 0.0091
(its knee takes Go1's 1.5 extra reduction).

The generated files are committed; this script is the source of truth.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from locojump import JOINT_NAMES, LEG_NAMES
from locojump.assets.go2_description import (
    FOOT_RADIUS,
    compute_go2_description,
    load_pinocchio_go2,
    to_json,
)
from locojump.assets.paths import GO2_RESOURCE_DIR
from locojump.atomic import write_text_atomic

ROTOR_INERTIA_SPIN_AXIS = 0.000111842  # URDF *_rotor links, about their spin axis
GEAR_HIP_THIGH = 6.33
NUM_TERRAIN_BOXES = 8  # fixed count so that per-world terrain fits batched model fields
TERRAIN_PARKED_Z = -10.0  # unused terrain boxes wait far below the floor


def gear_ratios(torque_limits: np.ndarray) -> np.ndarray:
    """Gear ratio per joint of one leg: the knee's extra reduction from its torque limit."""
    hip, thigh, knee = torque_limits[:3]
    return np.array([GEAR_HIP_THIGH, GEAR_HIP_THIGH * thigh / hip, GEAR_HIP_THIGH * knee / hip])


def _vec(v) -> str:
    return " ".join(f"{x:.9g}" for x in np.asarray(v, dtype=float).ravel())


def _inertial(inertia) -> str:
    i = np.asarray(inertia.inertia)
    full = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    return (f'<inertial pos="{_vec(inertia.lever)}" mass="{inertia.mass:.9g}" '
            f'fullinertia="{_vec(full)}"/>')


def robot_mjcf(foot_friction: float = 0.8) -> str:
    """The Go2 MJCF text (robot only, no floor)."""
    model, _, _ = load_pinocchio_go2()
    desc = compute_go2_description()
    gears = gear_ratios(desc.torque_limits)
    armature = ROTOR_INERTIA_SPIN_AXIS * gears**2
    imu = model.frames[model.getFrameId("imu")].placement.translation
    base = model.getJointId("root_joint")

    legs = []
    for leg_index, leg in enumerate(LEG_NAMES):
        ids = [model.getJointId(JOINT_NAMES[3 * leg_index + k]) for k in range(3)]
        names = JOINT_NAMES[3 * leg_index: 3 * leg_index + 3]
        lo = desc.joint_lower[3 * leg_index: 3 * leg_index + 3]
        hi = desc.joint_upper[3 * leg_index: 3 * leg_index + 3]
        side = 1.0 if leg.endswith("L") else -1.0
        knee = model.jointPlacements[ids[2]].translation
        foot = model.frames[model.getFrameId(f"{leg}_foot")].placement.translation
        legs.append(f"""
      <body name="{leg}_hip" pos="{_vec(model.jointPlacements[ids[0]].translation)}">
        {_inertial(model.inertias[ids[0]])}
        <joint name="{names[0]}" class="hip" range="{lo[0]:.6g} {hi[0]:.6g}"/>
        <geom class="visual" type="cylinder" size="0.046 0.02" pos="0 {side * 0.055:.4g} 0" euler="1.5708 0 0"/>
        <body name="{leg}_thigh" pos="{_vec(model.jointPlacements[ids[1]].translation)}">
          {_inertial(model.inertias[ids[1]])}
          <joint name="{names[1]}" class="thigh" range="{lo[1]:.6g} {hi[1]:.6g}"/>
          <geom name="{leg}_thigh_collision" class="collision" type="capsule" size="0.021"
                fromto="0 0 -0.04 0 0 {knee[2] + 0.03:.6g}"/>
          <body name="{leg}_calf" pos="{_vec(knee)}">
            {_inertial(model.inertias[ids[2]])}
            <joint name="{names[2]}" class="calf" range="{lo[2]:.6g} {hi[2]:.6g}"/>
            <geom name="{leg}_calf_collision" class="collision" type="capsule" size="0.013"
                  fromto="0 0 -0.01 0 0 {foot[2] + 0.05:.6g}"/>
            <geom name="{leg}_foot" class="foot" pos="{_vec(foot)}"/>
            <site name="{leg}_foot" pos="{_vec(foot)}" size="0.01"/>
            <site name="{leg}_touch" pos="{_vec(foot)}" size="{FOOT_RADIUS + 0.004:.4g}" rgba="0 0 0 0"/>
          </body>
        </body>
      </body>""")

    motors = "\n".join(
        f'    <motor name="{name.replace("_joint", "")}" joint="{name}" '
        f'ctrlrange="{-desc.torque_limits[i]:.6g} {desc.torque_limits[i]:.6g}"/>'
        for i, name in enumerate(JOINT_NAMES))
    touch = "\n".join(f'    <touch name="{leg}_touch" site="{leg}_touch"/>' for leg in LEG_NAMES)
    stand = np.concatenate([[0.0, 0.0, desc.stand_base_height, 1.0, 0.0, 0.0, 0.0], desc.stand_joint_pos])
    return f"""<!-- Generated by `python -m locojump.assets.go2` from example-robot-data's go2_description URDF.
     Do not edit by hand: change the generator and run it again. -->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <!-- 10 Newton iterations converge for a legged robot on flat contacts and bound the GPU step time. -->
  <option timestep="0.002" integrator="implicitfast" iterations="10" ls_iterations="20"/>
  <default>
    <default class="go2">
      <joint type="hinge" damping="0" frictionloss="0"/>
      <default class="hip"><joint axis="1 0 0" armature="{armature[0]:.6g}"/></default>
      <default class="thigh"><joint axis="0 1 0" armature="{armature[1]:.6g}"/></default>
      <default class="calf"><joint axis="0 1 0" armature="{armature[2]:.6g}"/></default>
      <default class="visual"><geom contype="0" conaffinity="0" group="1" rgba="0.2 0.2 0.22 1"/></default>
      <default class="collision">
        <geom contype="2" conaffinity="1" condim="3" group="3" rgba="0.6 0.6 0.65 1"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="{FOOT_RADIUS}" contype="2" conaffinity="1" condim="3"
              friction="{foot_friction:.4g} 0.005 0.0001" group="3" rgba="0.1 0.1 0.1 1"/>
      </default>
      <site group="4" rgba="1 0 0 1"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 {desc.stand_base_height:.6g}" childclass="go2">
      <freejoint name="root"/>
      {_inertial(model.inertias[base])}
      <geom name="base_collision" class="collision" type="box" size="0.1881 0.04675 0.057"/>
      <site name="imu" pos="{_vec(imu)}" size="0.01"/>{''.join(legs)}
    </body>
  </worldbody>
  <actuator>
{motors}
  </actuator>
  <sensor>
{touch}
  </sensor>
  <keyframe>
    <key name="stand" qpos="{_vec(stand)}" ctrl="{_vec(np.zeros(12))}"/>
  </keyframe>
</mujoco>
"""


def scene_mjcf(robot_file: str = "go2.xml") -> str:
    """Floor plane plus a fixed number of terrain boxes (parked below the floor until used)."""
    boxes = "\n".join(
        f'    <geom name="terrain_{i}" type="box" size="0.5 1.0 0.1" pos="0 0 {TERRAIN_PARKED_Z}" '
        f'contype="1" conaffinity="2" condim="3" friction="0.8 0.005 0.0001" rgba="0.45 0.42 0.38 1"/>'
        for i in range(NUM_TERRAIN_BOXES))
    return f"""<!-- Generated by `python -m locojump.assets.go2`. -->
<mujoco model="go2 scene">
  <include file="{robot_file}"/>
  <statistic center="0 0 0.2" extent="1.2"/>
  <visual><headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/><global azimuth="120" elevation="-20"/></visual>
  <asset>
    <texture type="2d" name="grid" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="grid" texture="grid" texrepeat="5 5" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2" condim="3"
          friction="0.8 0.005 0.0001"/>
{boxes}
  </worldbody>
</mujoco>
"""


def generated_files(foot_friction: float = 0.8) -> dict[str, str]:
    """File name -> text of everything the generator writes."""
    if not foot_friction > 0:
        raise ValueError(f"foot friction must be positive, got {foot_friction}")
    return {"go2.xml": robot_mjcf(foot_friction), "scene.xml": scene_mjcf("go2.xml"),
            "go2_description.json": to_json(compute_go2_description())}


def generate(out_dir: Path = GO2_RESOURCE_DIR, foot_friction: float = 0.8) -> list[Path]:
    paths = []
    for name, text in generated_files(foot_friction).items():
        write_text_atomic(Path(out_dir) / name, text)
        paths.append(Path(out_dir) / name)
    return paths


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out-dir", type=Path, default=GO2_RESOURCE_DIR)
    parser.add_argument("--foot-friction", type=float, default=0.8)
    parser.add_argument("--check", action="store_true",
                        help="exit non-zero if the committed files differ from what the generator writes")
    args = parser.parse_args(argv)
    if args.check:
        stale = [n for n, text in generated_files(args.foot_friction).items()
                 if not (args.out_dir / n).is_file() or (args.out_dir / n).read_text() != text]
        if stale:
            raise SystemExit(f"stale generated files in {args.out_dir}: {', '.join(stale)}; "
                             "run `python -m locojump.assets.go2`")
        print("generated Go2 files are up to date")
        return
    for path in generate(args.out_dir, args.foot_friction):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
