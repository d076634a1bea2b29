"""Many references as padded torch tensors on one device, for thousands of parallel envs.

State layout (D = 15, world frame): pos [0:3], vel [3:6], acc [6:9] (COM acceleration incl. gravity),
rpy [9:12], omega [12:15] (upright references: zeros). Past its length a reference is padded with its
last sample (state and contact), so a horizon running off the end sees the robot holding the final
state rather than zeros. Terrain: blocks [N, n_blocks_max, 3] of [x_start, x_end, top] with a mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from locojump.reference.builder import Reference, build_references
from locojump.reference.config import ReferenceConfig
from locojump.reference.segment import CONTROL_DT

POS = slice(0, 3)
VEL = slice(3, 6)
ACC = slice(6, 9)
RPY = slice(9, 12)
OMEGA = slice(12, 15)
STATE_DIM = 15
STATE_SLICES = {"pos": POS, "vel": VEL, "acc": ACC, "rpy": RPY, "omega": OMEGA}


@dataclass
class ReferenceLibrary:
    states: Tensor         # [N, T_max, 15] float32
    contact: Tensor        # [N, T_max, 4] bool
    lengths: Tensor        # [N] int64
    dt: float
    terrain: Tensor        # [N, n_blocks_max, 3] float32
    terrain_mask: Tensor   # [N, n_blocks_max] bool
    segments: list[list[dict]]

    @property
    def num_refs(self) -> int:
        return int(self.states.shape[0])

    @property
    def device(self) -> torch.device:
        return self.states.device

    @classmethod
    def from_references(cls, refs: list[Reference], device: str | torch.device = "cpu") -> ReferenceLibrary:
        if not refs:
            raise ValueError("ReferenceLibrary needs at least one reference")
        dts = {round(r.dt, 12) for r in refs}
        if len(dts) != 1:
            raise ValueError(f"all references must share one dt, got {sorted(dts)}")
        lengths = np.array([len(r.t) for r in refs])
        t_max, n = int(lengths.max()), len(refs)
        states = np.zeros((n, t_max, STATE_DIM), dtype=np.float32)
        contact = np.zeros((n, t_max, 4), dtype=bool)
        n_blocks = max(len(r.terrain.blocks) for r in refs)
        terrain = np.zeros((n, max(n_blocks, 1), 3), dtype=np.float32)
        mask = np.zeros((n, max(n_blocks, 1)), dtype=bool)
        for i, r in enumerate(refs):
            s = np.concatenate([r.pos, r.vel, r.acc, r.rpy, r.omega], axis=1)
            L = len(r.t)
            states[i, :L], states[i, L:] = s, s[-1]
            contact[i, :L], contact[i, L:] = r.contact, r.contact[-1]
            nb = len(r.terrain.blocks)
            terrain[i, :nb], mask[i, :nb] = r.terrain.blocks, True
        dev = torch.device(device)
        return cls(states=torch.as_tensor(states, device=dev), contact=torch.as_tensor(contact, device=dev),
                   lengths=torch.as_tensor(lengths, dtype=torch.int64, device=dev), dt=float(refs[0].dt),
                   terrain=torch.as_tensor(terrain, device=dev),
                   terrain_mask=torch.as_tensor(mask, device=dev),
                   segments=[r.segments for r in refs])

    @classmethod
    def build(cls, sequences: list, dt: float = CONTROL_DT, cfg: ReferenceConfig | None = None,
              device: str | torch.device = "cpu") -> ReferenceLibrary:
        """From sequences (specs, mappings or paths); all transitions go to the batched solver."""
        return cls.from_references(build_references(sequences, dt, cfg, batched=True), device)

    @classmethod
    def sample(cls, n: int, seed: int, sampler_cfg=None, cfg: ReferenceConfig | None = None,
               dt: float = CONTROL_DT, device: str | torch.device = "cpu") -> ReferenceLibrary:
        """n random references (see `sampler.sample_sequences`), deterministic in `seed`."""
        from locojump.reference.sampler import sample_sequences

        return cls.build(sample_sequences(n, seed, sampler_cfg, cfg), dt, cfg, device)

    def jump_landings(self) -> tuple[Tensor, Tensor]:
        """(steps [N, J] int64, targets [N, J, 3]) of every reference's jumps: the step of the planned
        touchdown (the end of the jump segment) and the planned landing COM position p_d. J is the most
        jumps of any reference; the missing ones have step -1."""
        return self._jump_table(lambda s: (s["t_end"], s["target"]["p_d"]))

    def jump_lift_offs(self) -> tuple[Tensor, Tensor]:
        """(steps [N, J] int64, velocities [N, J, 3]) of every reference's jumps: the planned lift-off, the
        first step of the jump segment with all four feet off in the contact table (t_lo into it), and the
        planned lift-off COM velocity v_lo. Layout as `jump_landings`."""
        starts, velocities = self._jump_table(lambda s: (s["t_start"], s["target"]["v_lo"]))
        ends = self._jump_table(lambda s: (s["t_end"], s["target"]["p_d"]))[0].cpu().numpy()
        flight = (~self.contact).all(-1).cpu().numpy()          # [N, T_max]
        steps = starts.cpu().numpy()
        for i, j in zip(*np.nonzero(steps >= 0), strict=True):
            steps[i, j] += int(flight[i, steps[i, j]:ends[i, j]].argmax())
        return torch.as_tensor(steps, device=self.device), velocities

    def _jump_table(self, event) -> tuple[Tensor, Tensor]:
        """Per reference and jump, `event(segment)` = (time s, 3-vector) as (step, value), padded with -1."""
        jumps = [[event(s) for s in segs if s["type"] == "jump"] for segs in self.segments]
        count = max((len(j) for j in jumps), default=0)
        steps = np.full((self.num_refs, count), -1, dtype=np.int64)
        values = np.zeros((self.num_refs, count, 3), dtype=np.float32)
        for i, ref_jumps in enumerate(jumps):
            for j, (time_s, value) in enumerate(ref_jumps):
                steps[i, j], values[i, j] = int(round(time_s / self.dt)), np.asarray(value, dtype=np.float32)
        return torch.as_tensor(steps, device=self.device), torch.as_tensor(values, device=self.device)

    def jump_difficulty(self, distance: tuple[float, float], height: float, gap: float) -> Tensor:
        """[N] in [0, 1]: the hardest jump of each reference, the mean of its distance within the
        `distance` range, its height over `height` and its gap over `gap` (the sampler's ranges);
        0 for a reference without jumps."""
        lo, hi = distance
        scores = np.zeros(self.num_refs, dtype=np.float32)
        for i, segs in enumerate(self.segments):
            for s in segs:
                if s["type"] != "jump":
                    continue
                t = s["target"]
                d = (t.get("distance", lo) - lo) / max(hi - lo, 1e-9)
                parts = [d, t.get("height", 0.0) / max(height, 1e-9), t.get("gap", 0.0) / max(gap, 1e-9)]
                scores[i] = max(scores[i], float(np.clip(parts, 0.0, 1.0).mean()))
        return torch.as_tensor(scores, device=self.device)

    def next_touchdown(self) -> Tensor:
        """[N, T_max + 1, 4] int64: for each step j and leg, the first step k >= j whose contact flag
        went False -> True (k-1 off, k on); T_max where there is none. Cached; used by the tracker."""
        cached = getattr(self, "_next_td", None)
        if cached is not None:
            return cached
        c = self.contact
        n, t_max, _ = c.shape
        td = torch.zeros_like(c)
        td[:, 1:] = c[:, 1:] & ~c[:, :-1]
        steps = torch.arange(t_max, device=c.device).view(1, t_max, 1).expand(n, t_max, 4)
        big = torch.full_like(steps, t_max)
        marked = torch.where(td, steps, big)
        # reverse cumulative minimum: the next touchdown at or after each step
        nxt = torch.flip(torch.cummin(torch.flip(marked, dims=[1]), dim=1).values, dims=[1])
        out = torch.cat([nxt, torch.full((n, 1, 4), t_max, dtype=nxt.dtype, device=c.device)], dim=1)
        self._next_td = out
        return out
