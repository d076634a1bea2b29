"""Batched Go2 physics: one MuJoCo Warp model and data for `num_envs` worlds, on cuda or cpu.

Torch sees the warp arrays through `wp.to_torch` (shared memory, no copies). Write them in place;
never rebind an array after a graph has been captured, because the graph holds its address.

Per-world model fields (friction, terrain box poses and sizes, floor height, the trunk's mass and
inertia, motor gains) get a leading nworld dimension at `put_model`, so terrain and domain
randomisation are plain tensor writes.

Over 400 lines because it is the one place that knows MuJoCo Warp's layout: the state views, the
per-world model fields and their setters, resets, the overflow flags and the graphs of its step.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import overload

import mujoco
import numpy as np
import torch

from locojump import JOINT_NAMES, LEG_NAMES
from locojump.assets.go2 import NUM_TERRAIN_BOXES, TERRAIN_PARKED_Z
from locojump.assets.paths import go2_scene_path, require_file
from locojump.env_masks import mask_of_ids
from locojump.envs.device import resolve_device

log = logging.getLogger(__name__)


class ContactOverflowError(RuntimeError):
    """MuJoCo Warp ran out of contact or constraint buffer in some worlds (contacts were dropped)."""


@dataclass
class SimConfig:
    num_envs: int = 4
    device: str = "auto"
    model_path: str | None = None      # default: resources/robots/go2/scene.xml
    # Contacts are pooled over worlds; constraint rows are strict per world. Sized from the model
    # in `contact_budget` unless given here.
    nconmax: int | None = None
    njmax: int | None = None
    overflow: str = "raise"            # "raise" | "warn"
    use_graph: bool = True             # capture `step` in a warp graph and replay it
    terrain_boxes: int = NUM_TERRAIN_BOXES


# Overflow bits that mean dropped contacts or constraints; solver iteration limits are not errors.
_BUFFER_OVERFLOW_MASK = 0
_OVERFLOW_NAMES: dict[int, str] = {}


def _overflow_bits():
    global _BUFFER_OVERFLOW_MASK
    if not _OVERFLOW_NAMES:
        import mujoco_warp as mjw

        kinds = mjw._src.types.OverflowType
        for name in ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "HFIELD", "NVMAX", "EPA_HORIZON"):
            if hasattr(kinds, name):
                _OVERFLOW_NAMES[int(getattr(kinds, name))] = name
                _BUFFER_OVERFLOW_MASK |= int(getattr(kinds, name))
    return _BUFFER_OVERFLOW_MASK, _OVERFLOW_NAMES


def contact_budget(mjm: mujoco.MjModel, terrain_boxes: int) -> tuple[int, int]:
    """(nconmax per world, njmax per world) from the model's collision geometry.

    Each foot sphere can touch the floor and two terrain boxes (one contact each); each leg capsule
    and the base box can touch the ground too (capsule: 2 contacts per surface, box: 4). The worst
    case is pooled across worlds, so a generous per-world figure costs little.
    """
    robot = mjm.geom_contype == 2
    kind = mjm.geom_type[robot]
    per_surface = np.where(kind == mujoco.mjtGeom.mjGEOM_SPHERE, 1, np.where(kind == mujoco.mjtGeom.mjGEOM_BOX, 4, 2))
    surfaces = min(3, 1 + terrain_boxes)  # a geom rarely straddles more than the floor and two boxes
    nconmax = int(per_surface.sum() * surfaces // 2)  # not every geom touches at once
    rows_per_contact = 2 * (3 - 1) if mjm.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else 1 + 2
    njmax = int(nconmax * rows_per_contact + mjm.njnt)
    return nconmax, njmax


class _StateColumns:
    """A read-only `Go2Sim` attribute: columns start:stop of its [N, ...] state array `view` ("qpos", ...),
    as a torch view. A table of these, rather than a property each, shows qpos/qvel's layout at a glance."""

    def __init__(self, view: str, start: int, stop: int, doc: str) -> None:
        self.view, self.start, self.stop, self.__doc__ = view, start, stop, doc

    @overload
    def __get__(self, sim: None, owner: type | None = None) -> _StateColumns: ...
    @overload
    def __get__(self, sim: Go2Sim, owner: type | None = None) -> torch.Tensor: ...

    def __get__(self, sim: Go2Sim | None, owner: type | None = None) -> torch.Tensor | _StateColumns:
        # on the class (help, docs) the descriptor itself; on a sim a view made at each access, as a property did
        return self if sim is None else getattr(sim, self.view)[:, self.start:self.stop]

    def __set__(self, sim: Go2Sim, value: object) -> None:
        raise AttributeError("Go2Sim's state views are read-only: write into them in place (sim.qpos[...] = ...)")


def terrain_box_geoms(centers: torch.Tensor, half_sizes: torch.Tensor, valid: torch.Tensor,
                      parked: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The terrain boxes' geom position, half size and bounding radius [..., K, 3 / 3 / -] from their
    centres and half sizes [..., K, 3] and valid [..., K]: a box that is not valid sits at `parked` [3]
    (below the floor) with a 0.1 m half size. One definition for `Go2Sim.set_terrain` and the per-reference
    tables of the masked reset (`TrackedGo2._terrain_tables`)."""
    pos = torch.where(valid[..., None], centers, parked)
    size = torch.where(valid[..., None], half_sizes, torch.full_like(half_sizes, 0.1))
    return pos, size, size.norm(dim=-1)


class Go2Sim:
    """N Go2 worlds on one device. All state is exposed as torch views of warp arrays."""

    def __init__(self, cfg: SimConfig | None = None, **overrides):
        import mujoco_warp as mjw
        import warp as wp

        cfg = cfg or SimConfig()
        for k, v in overrides.items():
            if not hasattr(cfg, k):
                raise TypeError(f"SimConfig has no field {k!r}")
            setattr(cfg, k, v)
        if cfg.num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {cfg.num_envs}")
        if cfg.overflow not in ("raise", "warn"):
            raise ValueError(f"overflow must be 'raise' or 'warn', got {cfg.overflow!r}")
        self.cfg = cfg
        self.device = resolve_device(cfg.device)
        self.num_envs = cfg.num_envs
        self._mjw, self._wp = mjw, wp
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)  # no per-kernel load chatter
        wp.init()
        self.wp_device = wp.get_device(self.device)

        path = require_file(Path(cfg.model_path) if cfg.model_path else go2_scene_path(), "MuJoCo model")
        self.mjm = mujoco.MjModel.from_xml_path(str(path))
        self.mjd = mujoco.MjData(self.mjm)
        key = mujoco.mj_name2id(self.mjm, mujoco.mjtObj.mjOBJ_KEY, "stand")
        if key >= 0:
            mujoco.mj_resetDataKeyframe(self.mjm, self.mjd, key)
        mujoco.mj_forward(self.mjm, self.mjd)
        self._ids()

        nconmax, njmax = contact_budget(self.mjm, len(self.terrain_geom_ids))
        self.nconmax = cfg.nconmax or nconmax
        self.njmax = cfg.njmax or njmax
        n = self.num_envs
        with wp.ScopedDevice(self.wp_device):
            # Per-world model fields: terrain boxes and friction, and the trunk's payload and the motor
            # strength that domain randomisation sets (a few hundred bytes per world).
            self.m = mjw.put_model(self.mjm, batch_sizes={
                "geom_pos": n, "geom_size": n, "geom_friction": n, "geom_aabb": n, "geom_rbound": n,
                "body_mass": n, "body_ipos": n, "body_inertia": n, "body_subtreemass": n,
                "actuator_gainprm": n})
            self.d = mjw.put_data(self.mjm, self.mjd, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
        self.m.opt.warn_overflow = 0  # we read d.overflow after each step and report it ourselves
        self._views()
        self._graphs: dict[int, object] = {}
        self._forward_graph = None
        self.overflow_count = 0          # worlds that overflowed, summed over steps
        self.overflow_events: dict[str, int] = {}

    # ------------------------------------------------------------------ setup
    def _ids(self) -> None:
        mjm = self.mjm
        name2id = mujoco.mj_name2id
        self.joint_qpos_adr = np.array([mjm.jnt_qposadr[name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)]
                                        for j in JOINT_NAMES])
        self.joint_dof_adr = np.array([mjm.jnt_dofadr[name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)]
                                       for j in JOINT_NAMES])
        if not (np.diff(self.joint_qpos_adr) == 1).all() or self.joint_qpos_adr[0] != 7:
            raise ValueError("model joints are not in FL, FR, RL, RR x (hip, thigh, calf) order after the free joint")
        self.foot_site_ids = [name2id(mjm, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in LEG_NAMES]
        self.foot_geom_ids = [name2id(mjm, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in LEG_NAMES]
        touch = [name2id(mjm, mujoco.mjtObj.mjOBJ_SENSOR, f"{leg}_touch") for leg in LEG_NAMES]
        if min(self.foot_site_ids + touch) < 0:
            raise ValueError("model lacks the Go2 foot sites or touch sensors (FL_foot, FL_touch, ...)")
        self.touch_adr = np.array([mjm.sensor_adr[i] for i in touch])
        # Index tensors on the device, made once: indexing with a list or numpy array copies host data on
        # every call, which a captured CUDA graph refuses.
        self._foot_site_index = torch.tensor(self.foot_site_ids, device=self.device)
        self._touch_index = torch.as_tensor(self.touch_adr, device=self.device)
        self.base_body_id = name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, "base")
        self.floor_geom_id = name2id(mjm, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.base_geom_id = name2id(mjm, mujoco.mjtObj.mjOBJ_GEOM, "base_collision")
        ids = [name2id(mjm, mujoco.mjtObj.mjOBJ_GEOM, f"terrain_{i}") for i in range(self.cfg.terrain_boxes)]
        self.terrain_geom_ids = [i for i in ids if i >= 0]
        self._foot_geom_index = torch.tensor(self.foot_geom_ids, device=self.device)
        self._ground_geom_index = torch.tensor([self.floor_geom_id, *self.terrain_geom_ids], device=self.device)
        self._terrain_geom_index = torch.tensor(self.terrain_geom_ids, dtype=torch.long, device=self.device)
        # On the device, like the index tensors: a reset copying them from the host would wait for the GPU
        # (a copy from pageable host memory synchronises), and a reset happens at nearly every policy step
        self.stand_qpos = torch.tensor(self.mjd.qpos.copy(), dtype=torch.float32, device=self.device)
        base = self.base_body_id
        self._nominal_base_ipos = torch.as_tensor(mjm.body_ipos[base], dtype=torch.float32, device=self.device)
        self._nominal_base_inertia = torch.as_tensor(mjm.body_inertia[base], dtype=torch.float32, device=self.device)
        self._parked_terrain_pos = torch.tensor([0.0, 0.0, TERRAIN_PARKED_Z], device=self.device)

    def _views(self) -> None:
        wp, d, m = self._wp, self.d, self.m
        t = wp.to_torch
        self.qpos = t(d.qpos)                  # [N, 19]: base pos 3, quat wxyz 4, joints 12
        self.qvel = t(d.qvel)                  # [N, 18]: base lin vel (world) 3, ang vel (base) 3, joints 12
        self.ctrl = t(d.ctrl)                  # [N, 12] joint torques, N*m
        self.sensordata = t(d.sensordata)
        self.site_xpos = t(d.site_xpos)        # [N, nsite, 3]
        self.xpos = t(d.xpos)
        self.subtree_com = t(d.subtree_com)    # [N, nbody, 3]
        self.time = t(d.time)
        self.overflow = t(d.overflow)
        self.qacc_warmstart = t(d.qacc_warmstart)
        self.qfrc_bias = t(d.qfrc_bias)        # [N, 18] gravity + Coriolis (RNE at zero acceleration)
        # what the controller, the env and the renderer read of a world between two steps, besides its state
        self._read_between_steps = (self.sensordata, self.site_xpos, self.xpos, self.subtree_com, self.qfrc_bias)
        self.contact_geom = t(d.contact.geom)  # [naconmax, 2] pooled over worlds
        self.contact_world = t(d.contact.worldid)
        self.contact_dist = t(d.contact.dist)
        self.nacon = t(d.nacon)
        self.geom_pos = t(m.geom_pos)          # [N, ngeom, 3] per world
        self.geom_size = t(m.geom_size)
        self.geom_friction = t(m.geom_friction)
        self.geom_aabb = t(m.geom_aabb)        # [N, ngeom, 2, 3]: local centre, half size
        self.geom_rbound = t(m.geom_rbound)
        self.body_mass = t(m.body_mass)        # [N, nbody] per world (payload randomisation)
        self.body_ipos = t(m.body_ipos)
        self.body_inertia = t(m.body_inertia)
        self.body_subtreemass = t(m.body_subtreemass)
        self.actuator_gainprm = t(m.actuator_gainprm)  # [N, nu, 10]; a motor's torque is gainprm[0] * ctrl
        # Geoms of the world body are static in MuJoCo Warp: their world pose is computed once in
        # put_data and never again from geom_pos, so moving terrain means writing these too.
        self.geom_xpos = t(d.geom_xpos)        # [N, ngeom, 3]
        self.mass = float(self.mjm.body_subtreemass[self.base_body_id])
        self.dt = float(self.mjm.opt.timestep)

    # ------------------------------------------------------------------ state views
    # MuJoCo's free-joint layout: qpos = base position 3, quaternion 4, joints 12; qvel = base linear
    # velocity 3, angular velocity 3, joints 12; joints in FL, FR, RL, RR x (hip, thigh, calf) order
    base_pos = _StateColumns("qpos", 0, 3, "Base position [N, 3], world frame.")
    base_quat = _StateColumns("qpos", 3, 7, "Base orientation [N, 4], quaternion wxyz.")
    base_lin_vel = _StateColumns("qvel", 0, 3, "Base linear velocity [N, 3] in the world frame.")
    base_ang_vel = _StateColumns("qvel", 3, 6, "Base angular velocity [N, 3] in the base frame (MuJoCo's "
                                 "free-joint convention).")
    joint_pos = _StateColumns("qpos", 7, 19, "Joint angles [N, 12].")
    joint_vel = _StateColumns("qvel", 6, 18, "Joint velocities [N, 12].")
    joint_bias_torque = _StateColumns("qfrc_bias", 6, 18, "Joint torques [N, 12] that hold the legs' own links "
                                      "against gravity and Coriolis forces.")

    @property
    def com_pos(self) -> torch.Tensor:
        """Whole-robot centre of mass (the base subtree), world frame, after the last step."""
        return self.subtree_com[:, self.base_body_id]

    @property
    def foot_pos(self) -> torch.Tensor:
        """Foot sphere centres [N, 4, 3], world frame, legs FL FR RL RR."""
        return self.site_xpos.index_select(1, self._foot_site_index)

    @property
    def foot_contact_force(self) -> torch.Tensor:
        """Normal contact force on each foot [N, 4], N (touch sensors around the foot spheres)."""
        return self.sensordata.index_select(1, self._touch_index)

    def foot_contact(self, threshold: float = 1.0) -> torch.Tensor:
        """Per-foot contact flag [N, 4]: normal force above `threshold` newtons."""
        return self.foot_contact_force > threshold

    def geom_in_contact(self, geom_id: int) -> torch.Tensor:
        """[N] bool: the geom touches anything (penetration or touching) after the last step."""
        slots = torch.arange(self.contact_geom.shape[0], device=self.contact_geom.device)
        active = (slots < self.nacon[0]) & (self.contact_dist <= 0) & (self.contact_geom == geom_id).any(-1)
        out = torch.zeros(self.num_envs, dtype=torch.int32, device=self.contact_geom.device)
        out.index_add_(0, self.contact_world.long(), active.int())
        return out > 0

    def base_touches_ground(self) -> torch.Tensor:
        """[N] bool: the trunk box touches the ground or terrain (the robot has fallen)."""
        return self.geom_in_contact(self.base_geom_id)

    # ------------------------------------------------------------------ stepping
    def step(self, substeps: int = 1) -> None:
        """Advance every world by `substeps` physics steps (a captured graph where possible), then check
        the overflow flags."""
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self._advance(substeps, self.cfg.use_graph)
        self.check_overflow()

    def step_raw(self, replay_graph: bool = True) -> None:
        """One physics step with no check and no host sync, for a loop that is itself captured.

        It launches on Warp's current stream. On the CPU it replays Warp's graph of one step unless
        `replay_graph` is False (inside an outer capture, which cannot nest another); on CUDA it never
        replays one, since `TrackedGo2` captures the whole loop. Call `check_overflow` (or read
        `buffer_overflow`) once per policy step.
        """
        self._advance(1, replay_graph and self.cfg.use_graph and not self.wp_device.is_cuda)

    def _advance(self, substeps: int, use_graph: bool) -> None:
        wp, mjw = self._wp, self._mjw
        with wp.ScopedDevice(self.wp_device):
            if not use_graph:
                for _ in range(substeps):
                    mjw.step(self.m, self.d)
                return
            graph = self._graphs.get(substeps)
            if graph is None:
                graph = self._graphs[substeps] = self._capture(substeps)
            wp.capture_launch(graph)

    def buffer_overflow(self) -> torch.Tensor:
        """[N] bool: the world dropped contacts or constraint rows since the flags were last cleared."""
        mask, _ = _overflow_bits()
        return (self.overflow & mask) != 0

    def clear_overflow(self, worlds: torch.Tensor | None = None) -> None:
        """Clear the overflow flags of the given worlds (a [N] bool mask; all by default)."""
        if worlds is None:
            self.overflow.zero_()
        else:
            self.overflow.masked_fill_(worlds, 0)

    def _capture(self, substeps: int):
        """Record `substeps` steps as a graph without moving the state.

        The eager step first compiles every kernel (cached in WARP_CACHE_PATH); whether capture also
        executes the launches differs between devices, so the state is saved and put back.
        """
        wp, mjw = self._wp, self._mjw
        saved = {name: getattr(self, name).clone() for name in ("qpos", "qvel", "ctrl", "time", "qacc_warmstart")}
        mjw.step(self.m, self.d)
        with wp.ScopedCapture() as capture:
            for _ in range(substeps):
                mjw.step(self.m, self.d)
        for name, value in saved.items():
            getattr(self, name).copy_(value)
        self.overflow.zero_()
        mjw.forward(self.m, self.d)
        return capture.graph

    def forward(self) -> None:
        """Recompute kinematics, contacts and sensors from qpos/qvel (after writing a state).

        With `use_graph` it replays a captured graph of MuJoCo Warp's forward. Why: run eagerly, its
        constraint solver's loop reads its stop condition back from the device at every iteration, its
        collision step allocates scratch arrays, and it launches ~110 kernels one by one; a reset pays that
        at nearly every policy step of a 4096-env training run (some env always resets). On an H100 at 4096
        worlds the graph takes 0.43 ms against 13.2 ms eager (benchmarks/RESULTS.md). forward moves no
        state (qpos, qvel, ctrl, time, the warm start), so recording it, which may execute it, is harmless."""
        wp, mjw = self._wp, self._mjw
        with wp.ScopedDevice(self.wp_device):
            if not self.cfg.use_graph:
                mjw.forward(self.m, self.d)
                return
            if self._forward_graph is None:
                mjw.forward(self.m, self.d)   # loads every kernel first: a capture refuses module loads
                with wp.ScopedCapture() as capture:
                    mjw.forward(self.m, self.d)
                self._forward_graph = capture.graph
            wp.capture_launch(self._forward_graph)

    def check_overflow(self) -> None:
        """Raise or warn (SimConfig.overflow) if any world overflowed, then clear the flags."""
        mask, names = _overflow_bits()
        bad = (self.overflow & mask) != 0
        count = int(bad.sum())  # one sync per call: the price of never being silent
        if count == 0:
            return
        flags = int(np.bitwise_or.reduce(self.overflow[bad].cpu().numpy()))  # rare path: host is fine
        kinds = [name for bit, name in names.items() if flags & bit]
        self.overflow.zero_()
        self.overflow_count += count
        for k in kinds:
            self.overflow_events[k] = self.overflow_events.get(k, 0) + count
        msg = (f"MuJoCo Warp buffer overflow ({', '.join(kinds)}) in {count} of {self.num_envs} worlds: "
               f"contacts or constraints were dropped (nconmax={self.nconmax}, njmax={self.njmax}); "
               "raise SimConfig.nconmax / njmax")
        if self.cfg.overflow == "raise":
            raise ContactOverflowError(msg)
        warnings.warn(msg, RuntimeWarning, stacklevel=3)

    # ------------------------------------------------------------------ resets and model fields
    def reset_worlds(self, env_ids: torch.Tensor, qpos: torch.Tensor | None = None,
                     qvel: torch.Tensor | None = None) -> None:
        """Set a subset of worlds to given states ([n, nq], [n, nv] for the n `env_ids`; default: the `stand`
        keyframe at rest). A wrapper of `reset_worlds_masked`, which does the work."""
        env_ids = torch.as_tensor(env_ids, device=self.qpos.device, dtype=torch.long).reshape(-1)
        n = env_ids.numel()
        if qpos is None:
            qpos = self.stand_qpos.expand(n, -1)
        if qvel is None:
            qvel = torch.zeros(n, self.qvel.shape[1], device=self.qvel.device)
        if qpos.shape != (n, self.qpos.shape[1]) or qvel.shape != (n, self.qvel.shape[1]):
            raise ValueError(f"reset states must be [{n}, {self.qpos.shape[1]}] qpos and "
                             f"[{n}, {self.qvel.shape[1]}] qvel; got {tuple(qpos.shape)} and "
                             f"{tuple(qvel.shape)}")
        if n == 0:
            return
        mask = mask_of_ids(env_ids, self.num_envs)
        full_qpos = self.qpos.index_copy(0, env_ids, qpos.to(self.qpos.device, self.qpos.dtype))
        full_qvel = self.qvel.index_copy(0, env_ids, qvel.to(self.qvel.device, self.qvel.dtype))
        self.reset_worlds_masked(mask, full_qpos, full_qvel)

    def reset_worlds_masked(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Set the worlds of the bool `mask` [N] to the rows of `qpos` [N, nq] and `qvel` [N, nv] (the other
        rows are not read). Fixed-shape masked writes and a forward of every world: no host sync, whatever
        the mask holds (an empty one leaves every world as it was)."""
        n, nq, nv = self.num_envs, self.qpos.shape[1], self.qvel.shape[1]
        if mask.shape != (n,) or mask.dtype != torch.bool:
            raise ValueError(f"a reset mask must be a [{n}] bool tensor, got {mask.dtype} {tuple(mask.shape)}")
        if qpos.shape != (n, nq) or qvel.shape != (n, nv):
            raise ValueError(f"masked reset states must be [{n}, {nq}] qpos and [{n}, {nv}] qvel; got "
                             f"{tuple(qpos.shape)} and {tuple(qvel.shape)}")
        mask = mask.to(self.qpos.device)
        rows = mask[:, None]
        torch.where(rows, qpos.to(self.qpos.device, self.qpos.dtype), self.qpos, out=self.qpos)
        torch.where(rows, qvel.to(self.qvel.device, self.qvel.dtype), self.qvel, out=self.qvel)
        self.ctrl.masked_fill_(rows, 0.0)
        self.qacc_warmstart.masked_fill_(rows, 0.0)
        # MuJoCo Warp's forward has no world mask: it would move every world's sensors and kinematics on to
        # its current state, whereas after a step they belong to the state before it (as mj_step leaves
        # them), so one env's reset changed what every other env's controller read next (touch forces by
        # ~6 %). The other worlds get back what they had; their next step then does not depend on it.
        kept = [(view, view.clone()) for view in self._read_between_steps]
        self.forward()
        for view, before in kept:
            torch.where(mask.view(-1, *([1] * (view.dim() - 1))), view, before, out=view)

    def set_foot_friction(self, friction: torch.Tensor) -> None:
        """Sliding friction of the feet per world [N] (MuJoCo takes the max of the two geoms)."""
        self.geom_friction[:, self._foot_geom_index, 0] = friction.to(self.geom_friction.dtype).reshape(-1, 1)

    def set_base_payload(self, mass: torch.Tensor, com_shift: torch.Tensor, check: bool = True) -> None:
        """A payload on the trunk per world: `mass` [N] kg added (may be negative) and the trunk's COM
        moved by `com_shift` [N, 3] m (trunk frame), its inertia scaled with its mass.

        The subtree masses of the trunk and the world are kept consistent, since MuJoCo Warp divides by
        them for the subtree COMs; the constraint solver's `invweight0` scalings stay those of the nominal
        model (they only set the soft-contact regularisation). `check=False` skips the check that the
        trunk keeps a mass, which reads `mass` on the host (a GPU sync at every reset).
        """
        b, mjm = self.base_body_id, self.mjm
        nominal = float(mjm.body_mass[b])
        if check and bool((mass <= -nominal).any()):
            raise ValueError(f"a payload of {float(mass.min()):.3g} kg leaves the {nominal:.3g} kg trunk no mass")
        dtype = self.body_mass.dtype
        mass = mass.to(self.body_mass.device, dtype)
        self.body_mass[:, b] = nominal + mass
        self.body_ipos[:, b] = self._nominal_base_ipos.to(dtype) + com_shift.to(mass)
        scale = ((nominal + mass) / nominal)[:, None]
        self.body_inertia[:, b] = self._nominal_base_inertia.to(dtype) * scale
        for body in {0, b}:       # the world and the trunk (the robot's root) hold the whole robot
            self.body_subtreemass[:, body] = float(mjm.body_subtreemass[body]) + mass

    def set_motor_strength(self, strength: torch.Tensor) -> None:
        """Torque per unit of command per world and joint, [N, 12] (1: nominal); the command is clipped
        to the torque limit first, as a weak or strong motor would be."""
        self.actuator_gainprm[:, :, 0] = strength.to(self.actuator_gainprm)

    def set_ground_friction(self, friction: torch.Tensor) -> None:
        self.geom_friction[:, self._ground_geom_index, 0] = friction.to(self.geom_friction.dtype).reshape(-1, 1)

    def set_terrain(self, centers: torch.Tensor, half_sizes: torch.Tensor, valid: torch.Tensor,
                    floor_height: torch.Tensor | float = 0.0) -> None:
        """Place the terrain boxes per world: centres and half sizes [N, K, 3], valid [N, K] bool.

        Boxes that are not valid are parked below the floor. `floor_height` [N] lowers the floor
        plane (a pit under gaps); the broadphase bounds (aabb, rbound) are updated with the sizes.
        """
        k = len(self.terrain_geom_ids)
        if centers.shape[1] > k:
            raise ValueError(f"{centers.shape[1]} terrain boxes asked for but the model has {k}; "
                             "regenerate the scene with more (NUM_TERRAIN_BOXES)")
        # device index tensors (a list index is a host copy, which waits for the GPU), and index_fill_ for
        # scalars for the same reason
        m = centers.shape[1]
        ids = self._terrain_geom_index[:m]
        parked = self._parked_terrain_pos.to(centers.device)
        pos, size, rbound = terrain_box_geoms(centers, half_sizes, valid, parked)
        self.geom_pos[:, ids] = pos.to(self.geom_pos.dtype)
        self.geom_size[:, ids] = size.to(self.geom_size.dtype)
        self.geom_aabb[:, :, 0].index_fill_(1, ids, 0.0)
        self.geom_aabb[:, ids, 1] = size.to(self.geom_aabb.dtype)
        self.geom_rbound[:, ids] = rbound.to(self.geom_rbound.dtype)
        if m < k:
            self.geom_pos[:, self._terrain_geom_index[m:]] = parked.to(self.geom_pos.dtype)
        # a float is filled in as a scalar: `view = float` makes a host tensor of it (lift_fresh), a host copy
        # on a GPU that a CUDA graph cannot hold, and torch.as_tensor of it would synchronise
        floor = self.geom_pos[:, self.floor_geom_id, 2]
        if isinstance(floor_height, torch.Tensor):
            floor.copy_(floor_height.to(self.geom_pos.dtype))
        else:
            floor.fill_(float(floor_height))
        # the world body sits at the origin with identity orientation: world pose = local pose
        static = self._ground_geom_index           # the floor and the terrain boxes
        self.geom_xpos[:, static] = self.geom_pos[:, static]
