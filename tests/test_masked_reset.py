"""Masked resets (CPU).

The env's reset takes the [N] bool mask of the episodes that end (its `reset_buf`) rather than their ids:
fixed-shape masked writes, no host sync. These tests hold it to the index reset it replaced (kept here
only, as the oracle `index_reset_as_before`), to the closed form of its random draws, and to one op
sequence whatever the mask holds."""

from __future__ import annotations

import pytest
import torch
from small_configs import small_locojump_cfg

from locojump.controllers.locojump_controller import LocoJumpController
from locojump.envs.locojump_env import NUM_ACTIONS, Go2LocoJumpEnv, build_library
from locojump.reference.library import POS, VEL

N = 3


def index_reset_as_before(env: Go2LocoJumpEnv, ids: torch.Tensor) -> None:
    """The index reset of 3a3de19 (`reset_idx(ids, new_reference=False)` with random starts, domain
    randomisation and the curriculum off), op for op: the oracle of the masked one."""
    if ids.numel() == 0:
        return
    world, sim, tracker = env.world, env.sim, env.tracker
    tracker.ptr.index_fill_(0, ids, 0)
    tracker.lag.index_fill_(0, ids, 0)
    tracker.pending.index_fill_(0, ids, False)
    world._place_terrain()
    state = tracker.current()["state"][ids]
    qpos = sim.stand_qpos.expand(len(ids), -1).clone()
    qpos[:, 0:3] = state[:, POS] - world.controller.com_offset
    qvel = torch.zeros(len(ids), sim.qvel.shape[1])
    qvel[:, 0:3] = state[:, VEL]
    sim.qpos[ids] = qpos
    sim.qvel[ids] = qvel
    sim.ctrl.index_fill_(0, ids, 0.0)
    sim.qacc_warmstart.index_fill_(0, ids, 0.0)
    others = torch.ones(N, dtype=torch.bool)
    others.index_fill_(0, ids, False)
    kept = [(view, view.clone()) for view in sim._read_between_steps]
    sim.forward()
    for view, before in kept:
        torch.where(others.view(-1, *([1] * (view.dim() - 1))), before, view, out=view)
    world.warp_controller.reset(ids, sim.foot_pos[ids].clone())       # the Warp controller's index form
    for buf in (env.episode_length_buf, env.episode_steps, env.actions, env.raw_actions, env.last_actions,
                env.delta_state, env.delta_feet, *env.episode_sums.values()):
        buf.index_fill_(0, ids, 0)
    env.episode_jumps.index_fill_(0, ids, 0)


def env_state(env: Go2LocoJumpEnv) -> dict[str, torch.Tensor]:
    """Everything a reset writes or a next step reads: the worlds, tracker, controller and buffers."""
    sim, tracker, ctrl = env.sim, env.tracker, env.world.warp_controller
    state = {"qpos": sim.qpos, "qvel": sim.qvel, "ctrl": sim.ctrl, "qacc_warmstart": sim.qacc_warmstart,
             **{f"read_between_steps_{i}": v for i, v in enumerate(sim._read_between_steps)},
             "ref": tracker.ref, "ptr": tracker.ptr, "lag": tracker.lag, "pending": tracker.pending,
             "geom_pos": sim.geom_pos, "geom_size": sim.geom_size,
             "qp_active_set": ctrl.qp_active_set, "time_in_state": ctrl.time_in_state, "started": ctrl.started,
             "last_forces": ctrl.last_forces, "landed": ctrl.landed, "liftoff_pos": ctrl.liftoff_pos,
             "liftoff_set": ctrl.liftoff_set, "episode_length": env.episode_length_buf,
             "episode_steps": env.episode_steps, "actions": env.actions, "raw_actions": env.raw_actions,
             "last_actions": env.last_actions, "delta_state": env.delta_state, "delta_feet": env.delta_feet,
             "episode_jumps": env.episode_jumps, "obs": env.obs_buf["policy"], "critic": env.obs_buf["critic"],
             **{f"sum_{k}": v for k, v in env.episode_sums.items()}}
    return {k: v.clone() for k, v in state.items()}


@pytest.fixture(scope="module")
def twin_envs() -> tuple[Go2LocoJumpEnv, Go2LocoJumpEnv]:
    """Two envs on one library with no random draw in a reset (the evaluation config)."""
    cfg = small_locojump_cfg(N)
    cfg.for_evaluation()
    library = build_library(cfg, cfg.reference.library_size_cpu, "cpu")
    return Go2LocoJumpEnv(cfg, "cpu", library=library, seed=1), Go2LocoJumpEnv(cfg, "cpu", library=library, seed=1)


@pytest.mark.parametrize("reset", [[], [1], [0, 2], [0, 1, 2]])
def test_the_masked_reset_leaves_the_state_the_index_reset_left(twin_envs, reset):
    """Same start, same actions: after the old index reset on one env and the masked reset on the other,
    the worlds, tracker pointers, controller state and buffers agree exactly, and so does the next step
    (which reads what the reset left in the warm starts, the delay line and the swing lift-off points).
    The envs not reset keep the sensors and kinematics of the state before their last step, which
    MuJoCo Warp's forward of every world would move on (an empty mask too)."""
    old, new = twin_envs
    ids = torch.tensor(reset, dtype=torch.long)
    mask = torch.zeros(N, dtype=torch.bool).index_fill_(0, ids, True)
    gen = torch.Generator().manual_seed(len(reset))
    for env in (old, new):
        env.reset()
    for _ in range(3):
        action = 0.3 * torch.randn(N, NUM_ACTIONS, generator=gen)
        for env in (old, new):
            env.step(action)
    for env in (old, new):   # physics alone last: the sensors and kinematics belong to the state before it
        env.world.step(env.decimation)
    before = env_state(old)
    assert all(torch.equal(before[k], v) for k, v in env_state(new).items())   # twins up to here
    old.tracker.ptr.add_(7)      # pointers and buffers away from a reset's values, so that a reset shows
    new.tracker.ptr.add_(7)
    index_reset_as_before(old, ids)
    new.reset_masked(mask, new_reference=False)
    for env in (old, new):
        env._update_robot_state()
        env.obs_buf = env._build_observations()
    a, b = env_state(old), env_state(new)
    for key in a:
        assert torch.equal(a[key], b[key]), key
    untouched = [k for k in ("qpos", "qvel", "episode_length", "last_forces") if torch.equal(a[k], before[k])]
    assert untouched == ([] if reset else ["qpos", "qvel", "episode_length", "last_forces"])
    action = 0.3 * torch.randn(N, NUM_ACTIONS, generator=gen)
    for env in (old, new):
        env.step(action)
    a, b = env_state(old), env_state(new)
    for key in a:
        assert torch.equal(a[key], b[key]), f"after the next step: {key}"


def test_the_index_reset_is_the_masked_one_on_the_mask_of_its_ids(twin_envs):
    """`reset_idx(ids)` (the API's form) and `reset_masked(mask)` are one implementation: same state."""
    old, new = twin_envs
    for env in (old, new):
        env.reset()
        env.step(torch.full((N, NUM_ACTIONS), 0.2))
    old.reset_idx(torch.tensor([2, 0]), new_reference=False)
    new.reset_masked(torch.tensor([True, False, True]), new_reference=False)
    a, b = env_state(old), env_state(new)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_masked_draws_are_the_all_env_draws_kept_where_the_mask_is_set():
    """Each random draw of a reset is made for every env and kept where the mask is set: the new
    references (curriculum on), random starts, friction, payload, motor strength, torque delay and start
    velocity are those of a generator replayed from the same state, in the masked envs only."""
    cfg = small_locojump_cfg(N)
    env = Go2LocoJumpEnv(cfg, "cpu", seed=2)
    env.step(torch.zeros(N, NUM_ACTIONS))
    mask = torch.tensor([True, False, True])
    keep = ~mask
    dr, tr = env.domain_rand, env.tracker
    before = {"ref": tr.ref.clone(), "ptr": tr.ptr.clone(), "friction": dr.friction.clone(),
              "mass": dr.payload_mass.clone(), "strength": dr.motor_strength.clone(),
              "delay": env.world.torque_delay.clone(), "qvel": env.sim.qvel.clone()}
    replay = torch.Generator().set_state(env.generator.get_state())
    env.reset_masked(mask)
    c = cfg.domain_rand
    curriculum = env.curriculum
    refs = curriculum.order.numel()
    allowed = ((curriculum.level + 1) * refs + curriculum.levels - 1) // curriculum.levels
    drawn_ref = curriculum.order[(torch.rand(N, generator=replay) * allowed).long().clamp(max=refs - 1)]
    offset = torch.cat([c.start_lin_vel * (2 * torch.rand(N, 3, generator=replay) - 1),
                        c.start_ang_vel * (2 * torch.rand(N, 3, generator=replay) - 1)], dim=-1)
    assert torch.equal(tr.ref[mask], drawn_ref[mask]) and torch.equal(tr.ref[keep], before["ref"][keep])
    stance_steps = torch.rand(N, 16, generator=replay)          # random start: 16 candidates per env
    last = (tr.lengths[tr.ref] - 1).float()
    first_try = (stance_steps[:, 0] * last).long()
    assert ((tr.ptr[mask] >= 0) & (tr.ptr[mask] <= last[mask].long())).all()
    assert torch.equal(tr.ptr[keep], before["ptr"][keep])
    two_feet = tr.contact[tr.ref, first_try].sum(-1) >= 2
    assert torch.equal(tr.ptr[mask & two_feet], first_try[mask & two_feet])
    lo, hi = c.friction_range
    friction = lo + (hi - lo) * torch.rand(N, generator=replay)
    torch.testing.assert_close(dr.friction[mask], friction[mask])
    assert torch.equal(dr.friction[keep], before["friction"][keep])
    lo, hi = c.payload_mass_range
    mass = lo + (hi - lo) * torch.rand(N, generator=replay)
    torch.testing.assert_close(dr.payload_mass[mask], mass[mask])
    assert torch.equal(dr.payload_mass[keep], before["mass"][keep])
    torch.rand(N, 3, generator=replay)                           # the payload's COM shift
    lo, hi = c.motor_strength_range
    strength = lo + (hi - lo) * torch.rand(N, 12, generator=replay)
    torch.testing.assert_close(dr.motor_strength[mask], strength[mask])
    assert torch.equal(dr.motor_strength[keep], before["strength"][keep])
    lo, hi = (ms * 1e-3 / env.sim.dt for ms in c.torque_delay_ms)
    delay = torch.floor(lo + (hi - lo) * torch.rand(N, generator=replay) + 0.5).long()
    assert torch.equal(env.world.torque_delay[mask], delay.clamp(0, env.world.tracking.max_torque_delay_steps)[mask])
    assert torch.equal(env.world.torque_delay[keep], before["delay"][keep])
    standing_vel = tr.current()["state"][:, VEL]
    torch.testing.assert_close(env.sim.qvel[mask, 0:3], (standing_vel + offset[:, :3])[mask])
    assert torch.equal(env.sim.qvel[keep], before["qvel"][keep])


def test_the_torch_controller_resets_by_mask_as_by_index():
    """LocoJumpController (the torch oracle of the Warp kernel): reset by ids and by mask agree."""
    gen = torch.Generator().manual_seed(0)
    by_ids, by_mask = LocoJumpController(4), LocoJumpController(4)
    feet = torch.randn(4, 4, 3, generator=gen)
    for c in (by_ids, by_mask):
        c.reset(None, feet)
        c.schedule.time_in_state.uniform_(0.1, 0.2, generator=torch.Generator().manual_seed(1))
        c.schedule.started.fill_(True)
        c.last_forces.fill_(3.0)
        c.landed.fill_(False)
    new_feet = torch.randn(4, 4, 3, generator=gen)
    ids = torch.tensor([1, 3])
    by_ids.reset(ids, new_feet[ids])
    by_mask.reset_masked(torch.tensor([False, True, False, True]), new_feet)
    for a, b in ((by_ids.schedule.time_in_state, by_mask.schedule.time_in_state),
                 (by_ids.schedule.started, by_mask.schedule.started), (by_ids.last_forces, by_mask.last_forces),
                 (by_ids.landed, by_mask.landed), (by_ids.swing.liftoff_pos, by_mask.swing.liftoff_pos)):
        assert torch.equal(a, b)
    assert torch.equal(by_mask.swing.liftoff_pos[0], feet[0]) and torch.equal(by_mask.swing.liftoff_pos[1], new_feet[1])


@pytest.mark.parametrize("task", ["go2_locojump", "go2_locojump_noref"])
def test_the_masked_reset_is_one_fixed_op_sequence_that_a_cuda_graph_could_hold(task):
    """The masked reset and the episode log dispatch the same aten ops whatever the mask holds (none, one,
    all envs), none of them a host read or a tensor made from host data (what CUDA graph capture refuses):
    no shape depends on the envs that reset. Training configs: every random draw of a reset runs."""
    from graph_safety import OpRecorder, graph_unsafe

    if task == "go2_locojump":
        env = Go2LocoJumpEnv(small_locojump_cfg(N), "cpu", seed=8)
    else:
        from locojump.envs.go2_noref_config import Go2NoRefCfg
        from locojump.envs.noref_env import Go2NoRefEnv

        cfg = Go2NoRefCfg()
        cfg.env.num_envs = N
        env = Go2NoRefEnv(cfg, "cpu", seed=8)
    env.step(torch.zeros(N, env.num_actions))

    def ops_of(mask: torch.Tensor) -> list[str]:
        recorder = OpRecorder()
        with recorder:
            env.episode_log.add(mask, env._episode_terms())
            env._on_episodes_end(mask)
            env.reset_masked(mask)
        return recorder.ops

    none = ops_of(torch.zeros(N, dtype=torch.bool))
    assert len(none) > 100 and not graph_unsafe(none)
    assert ops_of(torch.tensor([False, True, False])) == none
    assert ops_of(torch.ones(N, dtype=torch.bool)) == none
