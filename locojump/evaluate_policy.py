"""A trained residual policy on one sequence, and the same robots with a zero residual beside it.

    python -m locojump.evaluate --sequence F --load_run RUN [--checkpoint K] [--paired] [--plot out.png]
    python -m locojump.evaluate --sampled 100 --load_run RUN --paired     # held-out random references

The robots run through the RL env the policy was trained in, rebuilt from the run's saved configs with
`Go2LocoJumpCfg.for_evaluation` (no noise, randomisation or early termination), so the policy sees the
observations it was trained on. With `paired`, the first half of the envs gets a zero residual (the
model-based controller alone) and the second half the policy, on the same references from the same
starts: the two metric sets differ only by the residual. Metrics are those of `evaluate_sequence`
(locojump.metrics), sampled at the policy rate; a landing error is the COM's distance to the planned
landing point p_d when the tracker reaches that jump's touchdown step. Sampled references add
`per_reference` (each one's primitives, position MSE and fall) and, paired, `paired_position_change`: the
policy's relative change of position MSE with a 95 % bootstrap interval over the references
(locojump.metrics.paired_change), the spread that the choice of references alone gives.

With `plot` (--plot), one sequence's tracking figure (locojump.tracking_plot): the first env of each group
(paired: env 0, the controller alone, and env `group`, the policy) against the reference its tracker read,
recorded at the policy rate over that env's first episode.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from locojump.errors import LocoJumpError
from locojump.metrics import FirstEpisodeSums, paired_change
from locojump.progress import Ticker
from locojump.reference.library import POS, VEL
from locojump.tracking_plot import PlotLine, check_plot_path, groups_title, plot_lines

HELD_OUT_SEED = 1_000_003   # sampled evaluation references: a seed no training library uses by default
GROUP_LABELS = {"zero": "controller alone", "policy": "with the policy"}   # video captions, plot legends
GROUP_COLORS = {"zero": "tab:blue", "policy": "tab:orange"}


def _group_metrics(episodes: FirstEpisodeSums, landing: torch.Tensor, ids: slice, per_jump: bool) -> dict:
    out = episodes.metrics(ids)
    errors = landing[ids].cpu().numpy()                    # [envs, jumps], NaN: that landing was not reached
    reached = np.isfinite(errors)
    out["landing_error_mean"] = float(errors[reached].mean()) if reached.any() else None
    out["landings"] = int(reached.sum())
    if per_jump:                                           # one reference: the jumps are the same for all envs
        out["landing_errors"] = [float(np.nanmean(col)) if np.isfinite(col).any() else None for col in errors.T]
    return out


class TrackingRecorder:
    """The tracking plot's series of envs `ids`: after every policy step the env's COM position and
    velocity, the reference state and contacts its tracker stands at (what the env's rewards and
    `tracking_sq_errors` compare with) and the measured foot contacts. Kept on the env's device until
    `lines`: no host read per step, so a GPU evaluation keeps its pace."""

    def __init__(self, env, ids: list[int]) -> None:
        self.env_ids = list(ids)
        self.ids = torch.as_tensor(ids, dtype=torch.long, device=env.device)
        self.dt = float(env.dt)
        self.samples: list[list[torch.Tensor]] = []
        self.kept: list[torch.Tensor] = []

    def record(self, env, kept: torch.Tensor) -> None:
        """This step's sample (a copy: indexing gathers); `kept` [num_envs] marks the envs still in their
        first episode after it. The step that ends an episode is not kept: env.step has reset that env by
        then, so its state is already the next episode's start."""
        s = env.ref_state
        values = (env.com_pos, s[:, POS], env.com_vel, s[:, VEL], env.foot_contact, env.ref_contact)
        self.samples.append([v[self.ids] for v in values])
        self.kept.append(kept[self.ids])

    def lines(self, labels: list[str], colors: list[str]) -> list[PlotLine]:
        """One locojump.tracking_plot.PlotLine per recorded env, each over its first episode (a rollout
        records at least one step)."""
        fields = [torch.stack(column).cpu().numpy() for column in zip(*self.samples, strict=True)]   # [T, k, ...]
        # `kept` only falls from True to False (a first episode ends once): its sum is the episode's length
        lengths = torch.stack(self.kept).sum(0).tolist()
        out = []
        for j, (label, color, steps) in enumerate(zip(labels, colors, lengths, strict=True)):
            com, com_ref, vel, vel_ref, contact, contact_ref = (f[:steps, j:j + 1] for f in fields)
            out.append(PlotLine(label, color, np.arange(steps) * self.dt, com, com_ref, vel, vel_ref,
                                contact, contact_ref, env=self.env_ids[j]))
        return out


def _rollout(env, policy, zero_envs: int, label: str, recorder=None, frame_sink=None,
             frame_every: int = 0, tracking: TrackingRecorder | None = None) -> dict:
    """Each env's first episode: tracking sums, falls, completion and the COM's distance to each planned
    landing point when the tracker crosses its touchdown step. The first `zero_envs` get a zero residual.
    With a `recorder` (locojump.render.recorder.WorldRecorder), a frame every `frame_every` physics steps
    goes to `frame_sink`; with `tracking`, every step's sample goes to it."""
    targets = env.landing_events[1][env.tracker.ref]      # [n, J, 3]: only first episodes are counted
    episodes = FirstEpisodeSums(env)
    landing = torch.full(targets.shape[:2], float("nan"), dtype=torch.float64, device=env.device)
    obs = env.get_observations()
    ticker = Ticker(label)
    for k in range(int(env.max_episode_length)):
        ticker.tick(k * env.dt, env.max_episode_length * env.dt, " s of reference")
        with torch.inference_mode():
            actions = policy(obs).clone()
            actions[:zero_envs] = 0.0
        obs, _, dones, _ = env.step(actions)
        if recorder is not None and (k * env.decimation) % frame_every < env.decimation:
            frame_sink(recorder.render())
        if tracking is not None:
            tracking.record(env, episodes.active & ~dones)      # before add_step moves `active` on
        crossing = env.passed_landings & (episodes.active & ~dones)[:, None]     # passed before the resets
        distance = (env.com_pos[:, None] - targets).norm(dim=-1).double()
        landing = torch.where(crossing & landing.isnan(), distance, landing)
        episodes.add_step(env, dones)
        if not bool(episodes.active.any()):
            break
    return {"episodes": episodes, "landing": landing}


def _run_configs(run_dir: Path, checkpoint: Path) -> list:
    """The run's [env_cfg, train_cfg], with its checkpoint checked readable: both fail before the slow
    set-up (references, kernels)."""
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import read_checkpoint

    configs = load_run_configs(run_dir)
    read_checkpoint(checkpoint, map_location="cpu")
    return configs


def _evaluate(library, env_cfg, train_cfg, run_dir: Path | None, checkpoint: Path | None, group: int,
              device: str, paired: bool, max_time_factor: float, label: str, per_jump: bool, reference=None,
              video=None, video_every: int = 0, video_envs: int = 1,
              record: bool = False) -> tuple[dict, list[PlotLine]]:
    """The run's policy on `group` envs of `library` (env i: reference i % refs), and with `paired` the
    zero residual on `group` more envs with the same references beside them (the zero envs first).
    Without a checkpoint, the zero residual alone on `group` envs (the controller's baseline).
    With `video` (a locojump.render VideoWriter), the first `video_envs` policy envs are filmed, or
    with `paired` the first zero-residual env beside the first policy env. Returns the metrics and, with
    `record`, the tracking plot's lines of each group's first env (zero first), else []."""
    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.training.task_flow import load_inference_policy, zero_policy

    paired = paired and checkpoint is not None
    env_cfg.env.num_envs = 2 * group if paired else group
    env_cfg.for_evaluation()
    length_s = float(library.lengths.max()) * library.dt
    env_cfg.env.episode_length_s = max_time_factor * length_s
    env = Go2LocoJumpEnv(env_cfg, device, library=library, seed=train_cfg.seed)
    refs = torch.arange(group, device=env.device) % library.num_refs
    env.assign_references(torch.cat([refs, refs]) if paired else refs)
    if checkpoint is None:
        policy = zero_policy(env)
        zero = group
    else:
        _, policy = load_inference_policy(env, train_cfg, checkpoint, device)
        zero = group if paired else 0
    recorder = None
    if video is not None:
        from locojump.render.recorder import WorldRecorder

        ids, names = ([0, group], [GROUP_LABELS["zero"], GROUP_LABELS["policy"]]) if paired else (
            list(range(video_envs)), [f"policy, env {i}" for i in range(video_envs)])
        recorder = WorldRecorder(env.world, reference, every=video_every, env_ids=ids, names=names)
    if checkpoint is None:
        groups = {"zero": slice(0, group)}
    elif paired:
        groups = {"zero": slice(0, group), "policy": slice(group, 2 * group)}
    else:
        groups = {"policy": slice(0, group)}
    tracking = TrackingRecorder(env, [ids.start for ids in groups.values()]) if record else None
    try:
        r = _rollout(env, policy, zero, label, recorder, video.append if video is not None else None, video_every,
                     tracking)
    finally:
        if recorder is not None:
            recorder.close()
    common = {"run": run_dir.name if run_dir is not None else None,
              "checkpoint": checkpoint.name if checkpoint is not None else None, "device": device,
              "reference_duration_s": length_s, "sampled_at_s": env.dt}
    out = {**common, **{name: _group_metrics(r["episodes"], r["landing"], ids, per_jump)
                        for name, ids in groups.items()}}
    if not per_jump:   # sampled references, one env each: which of them fell, and how well each was tracked
        out["per_reference"] = _per_reference(library, {name: r["episodes"].per_env(ids)
                                                        for name, ids in groups.items()})
        if "zero" in groups and "policy" in groups:
            rows = out["per_reference"]
            out["paired_position_change"] = paired_change([row["zero"]["position_mse"] for row in rows],
                                                          [row["policy"]["position_mse"] for row in rows])
    lines = tracking.lines([GROUP_LABELS[k] for k in groups], [GROUP_COLORS[k] for k in groups]) if record else []
    return out, lines


def _describe_segments(segments: list[dict]) -> str:
    """One reference's primitives in a line, e.g. "trot 1.13m/s 2.4s | jump d=0.56 h=0.10 gap=0.00 | stand 0.6s"."""
    parts = []
    for s in segments:
        t, kind = s.get("target", {}), s["type"]
        if kind == "jump":
            parts.append(f"jump d={t['distance']:.2f} h={t['height']:.2f} gap={t['gap']:.2f}")
        elif kind in ("trot", "approach"):
            parts.append(f"{kind} {t['speed']:.2f}m/s {s['t_end'] - s['t_start']:.1f}s")
        else:
            parts.append(f"{kind} {s['t_end'] - s['t_start']:.1f}s")
    return " | ".join(parts)


def _per_reference(library, groups: dict[str, dict[str, list]]) -> list[dict]:
    """Per held-out reference (env i of each group tracks reference i): its primitives and each group's
    position MSE and fall, so that falls can be traced to the references that cause them."""
    segments = getattr(library, "segments", None)
    rows = []
    for i in range(len(next(iter(groups.values()))["fell"])):
        row = {"index": i}
        if segments is not None:
            row["segments"] = _describe_segments(segments[i])
        for name, values in groups.items():
            row[name] = {"position_mse": values["position_mse"][i], "fell": values["fell"][i]}
        rows.append(row)
    return rows


def evaluate_run_on_sequence(sequence: str | Path, run_dir: Path, checkpoint: Path, num_envs: int = 16,
                             device: str = "auto", paired: bool = False, max_time_factor: float = 1.5,
                             video=None, video_every: int = 0, video_envs: int = 1,
                             plot: Path | None = None) -> dict:
    """Metrics of the run's policy on `sequence` ({"policy": {...}}), and with `paired` also of the zero
    residual on the same reference ({"zero": {...}, "policy": {...}}); `video`: see `_evaluate`. With
    `plot`, the tracking figure (locojump.tracking_plot.plot_lines) of each group's first env is written
    there: with `paired`, the controller alone and the policy on the same axes."""
    from locojump.envs.device import resolve_device
    from locojump.reference import ReferenceLibrary, build_reference, load_sequence

    if plot is not None:
        plot = check_plot_path(plot)       # before the run, not after minutes of it
    env_cfg, train_cfg = _run_configs(run_dir, checkpoint)
    device = resolve_device(device)
    reference = build_reference(load_sequence(sequence), cfg=env_cfg.reference.builder)
    library = ReferenceLibrary.from_references([reference], device=device)
    result, lines = _evaluate(library, env_cfg, train_cfg, run_dir, checkpoint, num_envs, device, paired,
                              max_time_factor, f"evaluate {Path(str(sequence)).name}", per_jump=True,
                              reference=reference, video=video, video_every=video_every, video_envs=video_envs,
                              record=plot is not None)
    result = {"sequence": str(sequence), **result}
    if plot is not None:
        names = {k: GROUP_LABELS[k] for k in ("zero", "policy") if k in result}
        landing_targets = library.jump_landings()[1][0].double().cpu().numpy()
        plot_lines(lines, reference.terrain.blocks, landing_targets, groups_title(result, names), plot)
    return result


SAMPLERS = ("run", "task")
"""Where held-out sequences are drawn from: the run's own sampler, or the task's default one (runs trained on
different samplers are then measured on the same sequences)."""


def evaluate_run_on_sampled(count: int, run_dir: Path | None, checkpoint: Path | None, seed: int = HELD_OUT_SEED,
                            device: str = "auto", paired: bool = False, max_time_factor: float = 1.5,
                            sampler: str = "run") -> dict:
    """The run's policy on `count` held-out random references (one env each) from the run's own sampler
    (`sampler` "run") or the task's default one ("task"), drawn with `seed`, which must differ from the
    training library's; `paired` adds the zero residual. The references are built with the run's builder
    settings either way. With no run (`run_dir` None), the controller alone on the task's default sampler
    and configs."""
    from locojump.envs.device import resolve_device
    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
    from locojump.reference import ReferenceLibrary

    if count < 1:
        raise LocoJumpError(f"--sampled must be >= 1 sequences, got {count}")
    if sampler not in SAMPLERS:
        raise LocoJumpError(f"--sampler {sampler!r} is unknown; allowed: {', '.join(SAMPLERS)}")
    if run_dir is None:
        env_cfg, train_cfg, checkpoint = Go2LocoJumpCfg(), Go2LocoJumpPPOCfg(), None
    else:
        env_cfg, train_cfg = _run_configs(run_dir, checkpoint)
    if seed == env_cfg.reference.seed:
        raise LocoJumpError(f"--sample_seed {seed} is the training library's seed: those references are not "
                            "held out; pick another")
    device = resolve_device(device)
    sampler_cfg = (env_cfg if sampler == "run" else Go2LocoJumpCfg()).sampler_config()
    library = ReferenceLibrary.sample(count, seed, sampler_cfg, cfg=env_cfg.reference.builder, device=device)
    result, _ = _evaluate(library, env_cfg, train_cfg, run_dir, checkpoint, count, device, paired, max_time_factor,
                          f"evaluate {count} sampled", per_jump=False)
    return {"sampled": count, "sample_seed": seed, "sampler": sampler, **result}


def resolve_run(load_run: str, checkpoint: int, log_root: Path, experiment_name: str | None) -> tuple[Path, Path]:
    """(run folder, checkpoint path) as train/play find them; one-line errors otherwise."""
    from locojump.training.locojump_task import TASK
    from locojump.training.runs import find_checkpoint, find_run

    if not load_run:
        raise LocoJumpError("--load_run is needed to evaluate a trained policy")
    run_dir = find_run(Path(log_root) / (experiment_name or TASK), load_run, TASK)
    return run_dir, find_checkpoint(run_dir, checkpoint)
