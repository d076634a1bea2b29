"""The captured control loop steps the same robots as the eager one.

The whole `TrackedGo2.step(k)` (the controller kernel with its fused stance QP, MuJoCo Warp's step, the
step statistics and the tracker kernel, k times) is one Warp graph, on the CPU (APIC) as on CUDA. Each
is compared with plain eager stepping from the same start: a torch op left in the loop would run at
capture time only and make them differ. The graph's state must be the one the rest of the program sees
(tensors written in place, never rebound)."""

from __future__ import annotations

import pytest
import torch

from locojump.controllers.qp_solver import QPStatus
from locojump.envs.sim import SimConfig
from locojump.envs.tracking import TrackedGo2, TrackingConfig
from locojump.reference.library import ReferenceLibrary

SEQUENCE = {"primitives": [{"type": "trot", "duration": 1.0, "speed": 0.6},
                           {"type": "jump", "distance": 0.3}]}


def _world(library: ReferenceLibrary, device: str, use_graph: bool, envs: int = 3) -> TrackedGo2:
    world = TrackedGo2(library, SimConfig(num_envs=envs, device=device, use_graph=use_graph),
                       tracking=TrackingConfig(capture_graph=use_graph))
    world.reset()
    return world


def _run(world: TrackedGo2, policy_steps: int, decimation: int = 5) -> dict[str, torch.Tensor]:
    gen = torch.Generator(device=world.device).manual_seed(1)
    states = []
    for _ in range(policy_steps):
        delta = 0.02 * torch.randn(world.num_envs, 12, generator=gen, device=world.device)
        feet = 0.01 * torch.randn(world.num_envs, 4, 3, generator=gen, device=world.device)
        world.set_residual(delta, feet)
        world.step(decimation)
        states.append(torch.cat([world.sim.qpos, world.sim.qvel], dim=-1).clone())
    return {"states": torch.stack(states), "ptr": world.tracker.ptr.clone(),
            "torque_sq": world.torque_sq_mean.clone(), "qp_iterations": world.qp_iterations_mean.clone()}


@pytest.fixture(scope="module")
def library() -> ReferenceLibrary:
    return ReferenceLibrary.build([SEQUENCE], device="cpu")


@pytest.mark.slow
def test_cpu_graph_replay_matches_eager_physics(library):
    world = _world(library, "cpu", use_graph=True)
    graphed = _run(world, policy_steps=12)
    assert list(world._graphs) == [5], "the 5-step loop was not captured as one graph"
    eager = _run(_world(library, "cpu", use_graph=False), policy_steps=12)
    torch.testing.assert_close(graphed["states"], eager["states"], atol=1e-5, rtol=1e-5)
    assert torch.equal(graphed["ptr"], eager["ptr"])
    torch.testing.assert_close(graphed["torque_sq"], eager["torque_sq"], rtol=1e-5, atol=1e-3)
    assert graphed["torque_sq"].min() > 0
    torch.testing.assert_close(graphed["qp_iterations"], eager["qp_iterations"])


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_graph_replay_matches_eager_loop(library):
    gpu_library = ReferenceLibrary.build([SEQUENCE], device="cuda")
    world = _world(gpu_library, "cuda", use_graph=True)
    state_ptr = world.sim.qpos.data_ptr()
    graphed = _run(world, policy_steps=10)
    assert world._graphs, "the loop was not captured"
    assert world.sim.qpos.data_ptr() == state_ptr
    eager = _run(_world(gpu_library, "cuda", use_graph=False), policy_steps=10)
    # MuJoCo Warp's GPU contact solver sums with atomics (not bit-reproducible): close, not equal
    torch.testing.assert_close(graphed["states"], eager["states"], atol=2e-3, rtol=2e-3)
    assert torch.equal(graphed["ptr"], eager["ptr"])
    torch.testing.assert_close(graphed["torque_sq"], eager["torque_sq"], rtol=1e-2, atol=1.0)


def test_step_statistics_are_the_means_over_the_physics_steps(library):
    """`torque_sq_mean`, `qp_failure_rate` and `qp_iterations_mean` of one `step(k)` are the plain means of
    what the controller returned at each of its k physics steps."""
    world = _world(library, "cpu", use_graph=False)
    k = 5
    torque_sq, failed, iterations = [], [], []
    for i in range(3 * k):   # the last k steps are one policy step's
        out = world.physics_step(world.delta_state, world.delta_feet, 1.0 / k, i % k == 0)
        torque_sq.append((out.torque.double() ** 2).sum(-1))
        failed.append((out.qp_status != QPStatus.SOLVED).double())
        iterations.append(world.warp_controller.qp_iterations.double())
    last = slice(2 * k, 3 * k)
    torch.testing.assert_close(world.torque_sq_mean.double(), torch.stack(torque_sq[last]).mean(0),
                               rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(world.qp_failure_rate.double(), torch.stack(failed[last]).mean(0))
    torch.testing.assert_close(world.qp_iterations_mean.double(), torch.stack(iterations[last]).mean(0))
    # from a reset the first solve is cold (interior point iterations > 0); the warm start then takes over
    assert torch.stack(iterations).max() > 0 and (world.qp_iterations_mean < torch.stack(iterations[:k]).mean(0)).all()


def test_torque_delay_applies_the_torque_commanded_that_many_steps_before(library):
    """With a delay line, env b's applied torque (MuJoCo's ctrl) at step k is the controller's torque of
    step k - delay[b]; right after a reset the ring holds fewer, and the oldest torque since is used.
    The delay line is part of the captured loop: graph replay and eager stepping agree."""
    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2, TrackingConfig

    states = {}
    for use_graph in (False, True):
        world = TrackedGo2(library, SimConfig(num_envs=3, device="cpu", use_graph=use_graph),
                           tracking=TrackingConfig(capture_graph=use_graph, max_torque_delay_steps=5))
        world.reset()
        world.set_torque_delay(torch.arange(3), torch.tensor([0, 2, 5]))
        commanded, applied = [], []
        for _ in range(4):                              # 4 policy steps of 5 physics steps
            for _ in range(5):
                world.physics_step()                    # eager, to see every step's torque
                commanded.append(world.last_output.torque.clone())
                applied.append(world.sim.ctrl.clone())
        for k in range(len(applied)):
            for b, d in enumerate((0, 2, 5)):
                torch.testing.assert_close(applied[k][b], commanded[max(k - d, 0)][b])
        states[use_graph] = _run(world, policy_steps=3)["states"]
        assert bool(world._graphs) == use_graph
    torch.testing.assert_close(states[True], states[False], atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="0..5 physics steps"):
        world.set_torque_delay(torch.arange(1), torch.tensor([6]))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_policy_steps_with_resets_and_ppo_steps_never_synchronise():
    """With torch's sync debug mode on "error", policy steps in which envs time out and reset (masked: no
    `nonzero`), and PPO collection steps through LocoJumpRunner's device-side logger, make no host sync.
    Domain randomisation, random starts, the curriculum, pushes and noise on (the training config)."""
    from ppo_steps import NoWriter, ppo_collection_steps

    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
    from locojump.envs.locojump_env import NUM_ACTIONS, Go2LocoJumpEnv
    from locojump.training.runner import LocoJumpRunner

    cfg = Go2LocoJumpCfg()
    cfg.env.num_envs = 8
    env = Go2LocoJumpEnv(cfg, "cuda", library=ReferenceLibrary.build([SEQUENCE], device="cuda"), seed=0)
    runner = LocoJumpRunner(env, Go2LocoJumpPPOCfg().to_rsl_rl_dict(), log_dir=None, device="cuda")
    runner.logger.writer = NoWriter()
    zero = torch.zeros(8, NUM_ACTIONS, device="cuda")
    for _ in range(3):                      # kernel loads and the physics graph's capture come first
        env.step(zero)
    ppo_collection_steps(env, runner, 2)
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        for _ in range(3):
            env.episode_length_buf[:3].fill_(env.max_episode_length)     # three time-outs in this step
            _, _, dones, _ = env.step(zero)
        env.episode_length_buf[5:].fill_(env.max_episode_length)
        ppo_collection_steps(env, runner, 2)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert dones[:3].all()
    assert runner.logger.windows["length"].read(), "no episode reached the logger's window"
