"""The Go2 standing in N MuJoCo Warp worlds on joint PD plus gravity compensation.

    python -m locojump.envs.stand_demo --num_envs 4096 --seconds 10 [--device cuda]

Gravity compensation here is the static stance load: each foot carries its share of the weight
(split front/back by where the COM sits between the feet) and the joints hold it with
tau_ff = -J_foot^T f_ground, J from MuJoCo at the standing keyframe. PD on the joints keeps the pose.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco
import numpy as np
import torch

from locojump.envs.sim import Go2Sim, SimConfig
from locojump.errors import LocoJumpError, print_error


def stance_gravity_torques(mjm: mujoco.MjModel, mjd: mujoco.MjData, foot_site_ids: list[int]) -> np.ndarray:
    """Joint torques [12] that hold the robot's weight on four feet at the current (standing) pose."""
    mujoco.mj_forward(mjm, mjd)
    base = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, "base")
    com = mjd.subtree_com[base]
    weight = float(mjm.body_subtreemass[base]) * -mjm.opt.gravity[2]
    feet = np.stack([mjd.site_xpos[i] for i in foot_site_ids])
    x_front, x_rear = feet[:2, 0].mean(), feet[2:, 0].mean()
    front_share = (com[0] - x_rear) / (x_front - x_rear)  # moment balance about the rear feet
    shares = np.array([front_share, front_share, 1 - front_share, 1 - front_share]) / 2
    tau = np.zeros(mjm.nv)
    jac = np.zeros((3, mjm.nv))
    for share, site in zip(shares, foot_site_ids, strict=True):
        mujoco.mj_jacSite(mjm, mjd, jac, None, site)
        tau -= jac.T @ np.array([0.0, 0.0, share * weight])
    return tau[6:18]


def run_stand(num_envs: int, seconds: float, device: str = "auto", kp: float = 60.0, kd: float = 2.0,
              overflow: str = "raise") -> dict:
    sim = Go2Sim(SimConfig(num_envs=num_envs, device=device, overflow=overflow))
    q_stand = sim.stand_qpos[7:19].to(sim.qpos.device)
    tau_ff = torch.tensor(stance_gravity_torques(sim.mjm, sim.mjd, sim.foot_site_ids),
                          dtype=sim.ctrl.dtype, device=sim.ctrl.device)
    limit = torch.tensor(sim.mjm.actuator_ctrlrange[:, 1], dtype=sim.ctrl.dtype, device=sim.ctrl.device)
    nominal = float(sim.com_pos[0, 2])
    steps = int(round(seconds / sim.dt))
    heights = []
    start = time.perf_counter()
    for i in range(steps):
        tau = kp * (q_stand - sim.joint_pos) - kd * sim.joint_vel + tau_ff
        sim.ctrl.copy_(torch.clamp(tau, -limit, limit))
        sim.step(1)
        if i % 50 == 0 or i == steps - 1:
            heights.append(sim.com_pos[:, 2].clone())
    wall = time.perf_counter() - start
    h = torch.stack(heights)
    return {
        "num_envs": num_envs, "device": sim.device, "seconds": seconds, "steps": steps,
        "nominal_com_height": nominal,
        "final_com_height_mean": float(h[-1].mean()),
        "max_com_height_error": float((h - nominal).abs().max()),
        "wall_s": wall, "steps_per_s": steps * num_envs / wall,
        "overflow_worlds": sim.overflow_count,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Go2 standing demo on MuJoCo Warp")
    parser.add_argument("--num_envs", type=int, default=None, help="default: 4096 on cuda, 4 on cpu")
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N")
    args = parser.parse_args(argv)
    try:
        from locojump.envs.device import resolve_device

        device = resolve_device(args.device)
        n = args.num_envs or (4096 if device.startswith("cuda") else 4)
        print(json.dumps(run_stand(n, args.seconds, device), indent=2))
    except LocoJumpError as e:
        return print_error(e)
    return 0


if __name__ == "__main__":
    sys.exit(main())
