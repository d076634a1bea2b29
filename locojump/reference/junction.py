"""Landing/junction transitions: the colleague's eq. (6) solvers wrapped for world-frame segments.

The solvers work on s = [p_x, p_z, v_x, v_z] with an absolute COM height band; here each request is
shifted so that x starts at 0 and z is measured from the ground under the robot (after a step up the
band moves with the ground), and solved either one by one (CasADi/Ipopt, `solve_transition`) or all
at once (`solve_transitions_batched`). The lateral position is held; all four feet are in contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locojump.reference.segment import CONTROL_DT, Segment, TransitionTarget
from locojump.reference.srb import PlanningModel
from locojump.reference.transition import TransitionConfig, TransitionSolution, solve_transition


@dataclass(frozen=True)
class TransitionRequest:
    """From world state (pos0, vel0) to (pos_d, vel_d); vel's lateral part must be zero."""

    pos0: np.ndarray   # [3]
    vel0: np.ndarray   # [3]
    pos_d: np.ndarray  # [3]
    vel_d: np.ndarray  # [3]
    ground: float      # ground height under the transition

    def local(self) -> tuple[np.ndarray, np.ndarray]:
        """(s0, s_d) in the solver's frame: x from pos0, z above the ground."""
        x0, g = self.pos0[0], self.ground
        s0 = np.array([0.0, self.pos0[2] - g, self.vel0[0], self.vel0[2]])
        s_d = np.array([self.pos_d[0] - x0, self.pos_d[2] - g, self.vel_d[0], self.vel_d[2]])
        return s0, s_d


def transition_config_for(model: PlanningModel, base: TransitionConfig | None = None) -> TransitionConfig:
    """The solver config with the planning model's COM height band (heights above ground)."""
    from dataclasses import replace

    return replace(base or TransitionConfig(), z_min=model.z_min, z_max=model.z_max)


def solve_requests(requests: list[TransitionRequest], cfg: TransitionConfig,
                   batched: bool = False) -> list[TransitionSolution]:
    """Solve every request; a ValueError names the first infeasible one."""
    if not requests:
        return []
    local = [r.local() for r in requests]
    if not batched:
        out = []
        for r, (s0, s_d) in zip(requests, local, strict=True):
            try:
                out.append(solve_transition(s0, s_d, cfg))
            except ValueError as e:
                raise ValueError(
                    f"transition from {_fmt(r.pos0, r.vel0)} to {_fmt(r.pos_d, r.vel_d)}: {e}") from e
        return out
    import torch

    from locojump.reference.transition_batched import solve_transitions_batched

    s0 = torch.as_tensor(np.stack([s for s, _ in local]), dtype=torch.float64)
    s_d = torch.as_tensor(np.stack([s for _, s in local]), dtype=torch.float64)
    sol = solve_transitions_batched(s0, s_d, cfg)
    bad = (~sol.feasible).nonzero().flatten().tolist()
    if bad:
        r = requests[bad[0]]
        raise ValueError(f"{len(bad)} transitions infeasible (z band [{cfg.z_min:.3f}, {cfg.z_max:.3f}] m, "
                         f"F_z >= 0), first from {_fmt(r.pos0, r.vel0)} to {_fmt(r.pos_d, r.vel_d)}")
    return [TransitionSolution(coeffs=sol.coeffs[i].numpy(), t_f=float(sol.t_f[i]), cost=float(sol.cost[i]),
                               s0=local[i][0], s_d=local[i][1]) for i in range(len(requests))]


def _fmt(p: np.ndarray, v: np.ndarray) -> str:
    return f"p={np.round(p, 3).tolist()} v={np.round(v, 3).tolist()}"


def transition_segment(req: TransitionRequest, sol: TransitionSolution, dt: float = CONTROL_DT,
                       t_offset: float = 0.0) -> Segment:
    """The solved transition as a world-frame Segment on all four feet."""
    x0, y0, g = float(req.pos0[0]), float(req.pos0[1]), req.ground

    def evaluate(t: np.ndarray):
        t = np.asarray(t, dtype=float).reshape(-1)
        p, v, a = sol.sample(np.clip(t, 0.0, sol.t_f))
        n = t.size
        pos = np.column_stack([p[:, 0] + x0, np.full(n, y0), p[:, 1] + g])
        vel = np.column_stack([v[:, 0], np.zeros(n), v[:, 1]])
        acc = np.column_stack([a[:, 0], np.zeros(n), a[:, 1]])
        return pos, vel, acc, np.ones((n, 4), dtype=bool)

    target: TransitionTarget = {"pos_d": req.pos_d.tolist(), "vel_d": req.vel_d.tolist(), "t_f": sol.t_f,
                                "cost": sol.cost}
    return Segment("transition", sol.t_f, evaluate, target, dt, t_offset)
