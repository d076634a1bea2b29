"""Controller kernel against the stance QP inside it, on the same closed-loop states. JSON.

    python benchmarks/controller_kernel_parts.py                          # cuda if any, else cpu; B = 4096
    python benchmarks/controller_kernel_parts.py --device cpu --envs 512 --examples parkour
    python benchmarks/controller_kernel_parts.py --device cpu --dump out.pt   # also save the kernel's outputs

Why: on a GPU the controller kernel (one thread per env) is most of the policy step, and the stance QP is
only part of it (reference lookup, schedule, kinematics and swing legs are the rest). Timing both on the
same states shows how the kernel's time splits between the QP and the rest.

States: a zero-policy closed-loop rollout of each example (examples/sequences/<name>.yaml, one env, as
`python -m locojump.evaluate --policy zero` runs it) records the controller's inputs and state before every
physics step; a batch of B envs takes B of these steps spread evenly over the rollout (every phase: stance,
swing, flight, touchdowns), each env with its recorded controller state (schedule, lift-off points, the QP's
warm-start set). Then, each timed call from that same state (restored before each, outside the timing):

  * controller: one launch of ``controller_step_kernel`` (WarpLocoJumpController.step, single pass);
  * stance_qp: one launch of ``stance_qp_kernel`` (FusedStanceQP with the controller's QP constants, warm
    start on, warm sets from the states) on the QPs those controller steps solve: feet, stance legs and
    desired accelerations from the controller step's outputs, torque rows from the joint state (torch).

Seconds per launch (median and min over `repeats`; CUDA events on a GPU, wall clock on the CPU, where a
launch runs its threads one after another, so its time per env measures the per-thread work), and how the
warm starts went in each (the two should agree: same problems, the QP inputs rebuilt to float rounding).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # the start-up banner and module-load lines would go to stdout, into the JSON
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import device_name, emit, example_world  # noqa: E402

from locojump.assets import go2_description  # noqa: E402
from locojump.controllers.kinematics import Go2LegKinematics  # noqa: E402
from locojump.controllers.limits import available_torque  # noqa: E402
from locojump.controllers.rotations import quat_to_matrix  # noqa: E402
from locojump.controllers.stance_qp_kernel import FusedStanceQP, WarmStart  # noqa: E402
from locojump.controllers.warp_controller import WarpLocoJumpController  # noqa: E402

INPUTS = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "bias_torque",
          "foot_contact_force", "ref_index", "ref_ptr", "delta_state", "delta_feet")
"""WarpLocoJumpController.step's tensor arguments, in its order."""
STATE = ("time_in_state", "last_contact", "started", "landed", "last_forces", "liftoff_pos", "liftoff_set",
         "qp_active_set")
"""WarpLocoJumpController's state tensors (updated in place by a step)."""
OUTPUTS = ("torque", "forces", "qp_status", "qp_iterations", "qp_warm", "desired_acc", "foot_target", "com_pos",
           "com_vel", "contact", "swing_progress", "stance_duration", "swing_duration")


def record_rollout(name: str, device: str, max_steps: int | None) -> tuple[list[dict], WarpLocoJumpController]:
    """The controller's inputs and state before every physics step of a one-env zero-policy rollout."""
    world, length = example_world(name, 1, device)
    ctrl = world.warp_controller
    step = ctrl.step
    records: list[dict] = []

    def recording_step(*args, **kwargs):
        # step_tracked passes `ctrl` (MuJoCo's) as a 13th argument: not recorded, the timed steps leave it out
        bound = dict(zip(INPUTS, args, strict=False)) | kwargs
        rec = {k: (None if bound.get(k) is None else bound[k].clone()) for k in INPUTS}
        rec |= {k: getattr(ctrl, k).clone() for k in STATE}
        records.append(rec)
        return step(*args, **kwargs)

    ctrl.step = recording_step
    steps = length if max_steps is None else min(length, max_steps)
    for _ in range(steps):
        world.step(1)
        if bool(world.tracker.done.all()):
            break
    ctrl.step = step
    return records, world


def batch_of(records: list[dict], num_envs: int) -> dict:
    """Env i gets recorded step i * len(records) // num_envs (None inputs stay None)."""
    picks = [records[i * len(records) // num_envs] for i in range(num_envs)]
    return {k: None if picks[0][k] is None else torch.cat([p[k] for p in picks]).contiguous()
            for k in INPUTS + STATE}


def qp_inputs(ctrl: WarpLocoJumpController, batch: dict) -> tuple:
    """The stance QP the controller step just solved, rebuilt from its outputs: stance legs (landed and not
    lifted off early), feet relative to the COM, desired accelerations, world inertia, torque rows."""
    cfg, p = ctrl.cfg, ctrl.params
    desc = go2_description()
    rot = quat_to_matrix(batch["base_quat"])
    kin = Go2LegKinematics(desc, device=ctrl.device)
    feet = kin.foot_position_in_world(batch["base_pos"], rot, batch["joint_pos"])
    stance = ctrl.landed.clone()
    if cfg.early_lift_off_window is not None:
        touching = batch["foot_contact_force"] > p.contact_threshold
        lifted = stance & ~touching & (ctrl.stance_duration - ctrl.time_in_state < cfg.early_lift_off_window)
        stance = stance & ~lifted
    inertia_body = torch.tensor(desc.com_inertia_stand, dtype=torch.float32, device=ctrl.device)
    inertia = rot @ inertia_body @ rot.transpose(-1, -2)
    blocks = -kin.jacobian(batch["joint_pos"]).transpose(-1, -2) @ rot.transpose(-1, -2).unsqueeze(1)
    f32 = dict(dtype=torch.float32, device=ctrl.device)
    lower, upper = available_torque(batch["joint_vel"], torch.tensor(desc.torque_limits, **f32),
                                    torch.tensor(desc.velocity_limits, **f32))
    if batch["bias_torque"] is not None:
        lower, upper = lower - batch["bias_torque"], upper - batch["bias_torque"]
    return (feet - ctrl.com_pos.unsqueeze(-2)).contiguous(), stance, ctrl.desired_acc.clone(), inertia.contiguous(), \
        blocks.contiguous(), lower.contiguous(), upper.contiguous()


def time_launches(call, restore, device: str, repeats: int) -> list[float]:
    """Seconds of each of `repeats` calls, `restore()` before each (untimed), after two warm-up calls."""
    cuda = device.startswith("cuda")
    times = []
    for i in range(repeats + 2):
        restore()
        if cuda:
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            torch.cuda.synchronize()
            start.record()
            call()
            end.record()
            torch.cuda.synchronize()
            t = start.elapsed_time(end) / 1e3
        else:
            t0 = time.perf_counter()
            call()
            t = time.perf_counter() - t0
        if i >= 2:
            times.append(t)
    return times


def _summary(times: list[float], num_envs: int) -> dict:
    return {"launch_s_median": statistics.median(times), "launch_s_min": min(times),
            "per_env_us_median": 1e6 * statistics.median(times) / num_envs,
            "per_env_us_min": 1e6 * min(times) / num_envs}


def _outcomes(warm: torch.Tensor, has_qp: torch.Tensor) -> dict:
    counts = torch.bincount(warm[has_qp].long().cpu(), minlength=len(WarmStart))
    return {w.name.lower(): int(counts[w]) for w in WarmStart}


def run(name: str, num_envs: int, device: str, repeats: int, max_steps: int | None, dump: dict | None) -> dict:
    records, world = record_rollout(name, device, max_steps)
    batch = batch_of(records, num_envs)
    library = SimpleNamespace(states=world.tracker.states, contact=world.tracker.contact,
                              lengths=world.tracker.lengths, terrain=world.terrain, terrain_mask=world.terrain_mask)
    t = world.tracking
    ctrl = WarpLocoJumpController(num_envs, library, world.warp_controller.cfg, device=device,
                                  horizon_steps=t.horizon_steps, horizon_spacing=t.horizon_spacing,
                                  contact_threshold=t.contact_threshold, control_dt=world.sim.dt)

    def restore_controller() -> None:
        for k in STATE:
            getattr(ctrl, k).copy_(batch[k])

    step = lambda: ctrl.step(*(batch[k] for k in INPUTS))  # noqa: E731
    controller_times = time_launches(step, restore_controller, device, repeats)
    restore_controller()
    step()
    if dump is not None:
        dump[name] = {k: getattr(ctrl, k).cpu().clone() for k in OUTPUTS + STATE} | {
            f"reference_{i}": r.cpu().clone() for i, r in enumerate(ctrl.reference)}
    has_qp = ctrl.forces[..., 2].abs().sum(-1) > 0  # a stance leg carries at least f_min
    row = {"example": name, "num_envs": num_envs, "device": device_name(device), "rollout_steps": len(records),
           "controller": _summary(controller_times, num_envs) | {"warm_outcomes": _outcomes(ctrl.qp_warm, has_qp)}}

    args = qp_inputs(ctrl, batch)
    qp = FusedStanceQP(num_envs, device=device, warm_start=True, mass=1.0)
    qp.params = ctrl.qp_params  # the controller's own QP constants

    def restore_qp() -> None:
        qp.active_set.copy_(batch["qp_active_set"])

    qp_times = time_launches(lambda: qp.solve(*args), restore_qp, device, repeats)
    restore_qp()
    qp.solve(*args)
    row["stance_qp"] = _summary(qp_times, num_envs) | {
        "warm_outcomes": _outcomes(qp.warm, has_qp),
        "forces_max_abs_diff_to_controller_n": float((qp.forces - ctrl.forces).abs().max())}
    row["stance_qp_fraction_of_controller_median"] = (row["stance_qp"]["launch_s_median"]
                                                      / row["controller"]["launch_s_median"])
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda:0" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--envs", type=int, default=4096)
    parser.add_argument("--examples", nargs="+", default=["trot_jump_transitions", "parkour"])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=None, help="cut each rollout at this many physics steps")
    parser.add_argument("--dump", type=str, default="", help="save the controller step's outputs here (torch.save)")
    args = parser.parse_args()
    dump = {} if args.dump else None
    report = {"benchmark": "controller_kernel_parts", "device": device_name(args.device), "torch": torch.__version__,
              "warp": wp.__version__, "rows": []}
    for name in args.examples:
        row = run(name, args.envs, args.device, args.repeats, args.max_steps, dump)
        print(row, file=sys.stderr, flush=True)
        report["rows"].append(row)
    if dump is not None:
        torch.save(dump, args.dump)
    emit(report)


if __name__ == "__main__":
    main()
