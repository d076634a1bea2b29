"""Config of the `go2_locojump` task (residual PPO over the centroidal-QP controller), legged_gym style.

All numbers of the task live here as plain nested classes, so a run is described by one object that
can be written to the log dir (`to_dict`) and read back by play (`update_from_dict`). `BaseConfig`
instantiates the nested classes, so changing `cfg.env.num_envs` on one instance leaves the class
defaults (and other instances) alone.

The controller's, the reference builder's and the sampler's settings are their own dataclasses
(`ControllerConfig`, `ReferenceConfig`, `SamplerConfig`), held here as members: their defaults are
defined once, in those classes, and every field of them is saved with a run, so retuning a default
later does not change how an old checkpoint replays. Their frozen parts (the planning model, the pronk
and trot parameters) change with `dataclasses.replace`.

Report section II.E: observation [x, r, x_1^ref .. x_nh^ref], action [dx_1^ref, dr], reward
||x - (x_1^ref + dx_1^ref)||_R. The PPO numbers are CAJun's (see /work/shared/NOTES.md).
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import fields, is_dataclass, replace
from typing import Any

import numpy as np

from locojump.controllers.locojump_controller import ControllerConfig
from locojump.metrics import FallCriteria
from locojump.reference.config import ReferenceConfig
from locojump.reference.sampler import SamplerConfig

SYNC_FREE_GAUSSIAN = "locojump.training.distribution:SyncFreeGaussianDistribution"
"""The actor's action distribution: rsl-rl's Gaussian, sampled without a host read (see that module). Runs
saved with rsl-rl's "GaussianDistribution" load and resume as they are: the two share their parameters."""


class BaseConfig:
    """Nested config classes, instantiated recursively so that instances own their values."""

    def __init__(self) -> None:
        _instantiate_members(self)

    def to_dict(self) -> dict[str, Any]:
        return _to_dict(self)

    def update_from_dict(self, data: dict[str, Any]) -> None:
        """Overwrite fields from a (saved) dict; unknown keys are an error so stale files are noticed."""
        _update(self, data, type(self).__name__)


def fields_of(section: object) -> dict[str, Any]:
    """The fields of one config section (nested class instance) as a dict, sub-sections as dicts."""
    return _to_dict(section)


def _is_dataclass_instance(value: object) -> bool:
    return is_dataclass(value) and not isinstance(value, type)


def _instantiate_members(obj: object) -> None:
    for name in dir(obj):
        if name.startswith("__"):
            continue
        value = getattr(obj, name)
        if inspect.isclass(value):
            instance = value()
            setattr(obj, name, instance)
            _instantiate_members(instance)
        elif isinstance(value, (list, dict)) or _is_dataclass_instance(value):
            setattr(obj, name, copy.deepcopy(value))  # class-level mutables would be shared otherwise


def _plain(value: Any) -> Any:
    """A field value as YAML-safe data: dataclasses as dicts, tuples and arrays as lists."""
    if _is_dataclass_instance(value):
        return {f.name: _plain(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return copy.deepcopy(value)


def _restored(current: Any, value: Any, where: str) -> Any:
    """`value` (plain data read back) in the type of the field's `current` value."""
    if _is_dataclass_instance(current):
        if not isinstance(value, dict):
            raise KeyError(f"{where} must be a mapping of {type(current).__name__} fields, got {value!r}")
        names = {f.name for f in fields(current)}
        # a field the saved dict lacks was added later: take the value that rebuilds the run as it was trained
        changes = {k: v for k, v in getattr(current, "FOR_CONFIGS_SAVED_WITHOUT", {}).items() if k not in value}
        for key, item in value.items():
            if key not in names:
                raise KeyError(f"{where} has no field {key!r}")
            changes[key] = _restored(getattr(current, key), item, f"{where}.{key}")
        return replace(current, **changes)
    if isinstance(current, tuple) and isinstance(value, (list, tuple)):
        if len(current) == len(value):
            return tuple(_restored(c, v, f"{where}[{i}]") for i, (c, v) in enumerate(zip(current, value, strict=True)))
        return tuple(value)
    if isinstance(current, np.ndarray):
        return np.asarray(value, dtype=current.dtype)
    return value


def _is_field(obj: object, name: str) -> bool:
    return not name.startswith("_") and not callable(getattr(obj, name))


def _to_dict(obj: object) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in dir(obj):
        if not _is_field(obj, name):
            continue
        value = getattr(obj, name)
        if hasattr(value, "__dict__") and not isinstance(value, type) and not _is_dataclass_instance(value):
            out[name] = _to_dict(value)
        else:
            out[name] = _plain(value)
    return out


def _update(obj: object, data: dict[str, Any], where: str) -> None:
    for name, value in data.items():
        if not hasattr(obj, name) or not _is_field(obj, name):
            raise KeyError(f"{where} has no field {name!r}")
        current = getattr(obj, name)
        if _is_dataclass_instance(current) or not hasattr(current, "__dict__"):
            setattr(obj, name, _restored(current, value, f"{where}.{name}"))
        elif isinstance(value, dict):
            _update(current, value, f"{where}.{name}")
        else:
            raise KeyError(f"{where}.{name} is a section; expected a mapping, got {value!r}")


class Go2LocoJumpCfg(BaseConfig):
    """Environment: sim + reference tracker + model-based controller, a policy adding residuals."""

    class env:
        num_envs = 4096              # GPU default
        num_envs_cpu = 8             # CPU default: one controller step costs tens of ms there
        num_envs_play = 64           # play on the GPU: metrics over this many references
        episode_length_s = 10.0      # time-out; references of 1-5 primitives last 1-12 s
        decimation = 5               # physics (= controller) steps per policy step: 500 Hz / 100 Hz
        physics_dt = 0.002           # must equal the model's and the references' dt (checked)
        nconmax: int | None = None   # MuJoCo Warp buffers; None: sized from the model
        njmax: int | None = None
        overflow = "warn"            # a training run must not stop on one world's dropped contacts
        # torch.compile backend for the env's per-step tensor math (state, events, terminations, rewards,
        # observations: ~590 small ops per policy step, the uncaptured ~22 ms of a 4096-env step on an H100);
        # None runs it eagerly. "inductor" fuses it into a few kernels on a GPU; "aot_eager" only traces it.
        compile_backend: str | None = None

    class reference:
        # Random references sampled once at start-up, one per env at 4096 envs. With 512, the second GPU run
        # tracked its own training references 15 % better than the controller alone and held-out ones 16 %
        # worse: it had learned the references, not the tracking. With 4096, all three variants of a sweep
        # beat the controller on 100 held-out references after 288 iterations (README, "Residual policy").
        # They cost ~50 s of sampling at start-up and ~1.7 GB of GPU memory.
        library_size = 4096
        library_size_cpu = 16
        seed = 0
        random_start = True          # start episodes at a random step of the reference
        # Observation horizon: n_h future states, `horizon_spacing` physics steps apart (0.5 s ahead),
        # the same reach as the controller's contact horizon below.
        horizon_steps = 10
        horizon_spacing = 25
        # Controller contact horizon and tracker progress rule (locojump/envs/tracking.py)
        controller_horizon_steps = 50
        controller_horizon_spacing = 5
        touchdown_window = 25
        contact_threshold = 5.0

        # the random sequences of the library, and how each is turned into a reference
        sampler = SamplerConfig()
        builder = ReferenceConfig()

    # the model-based controller the residual acts on (gains, QP weights and solver, swing legs)
    controller = ControllerConfig()

    class control:
        """Residual scales: a policy output of 1 moves the reference (or a landing target) this much."""

        # Which residual entries the policy sets (locojump/envs/action_spaces.py): "full", all 24 of the
        # report's [dx_ref, dr]; "sagittal", the 10 of the x-z plane the references move in (x, z, pitch and
        # their rates; front and hind feet's x and z, mirrored left/right), the rest held at zero.
        action_space = "full"
        delta_pos = 0.05             # m
        delta_rpy = 0.10             # rad
        delta_vel = 0.30             # m/s
        delta_omega = 0.50           # rad/s
        delta_feet = 0.05            # m, per foot, x and y of its landing target
        # m, per foot, z of its landing target. The terrain sets where a foot lands in height; its target's z
        # only sets when (below the ground: early, and the tracker skips reference; above: late, it holds).
        # In CPU pilots (128 envs x 24, 300 iterations, 30 held-out references) a 5 cm scale let the policy
        # put its feet down early: the tracker skipped 0.14 s of reference per episode (0.03 s with the
        # controller alone) and position MSE rose 0.00070 -> 0.00093; at 1 cm it skipped 0.04 s, 0.00078.
        delta_feet_z = 0.01
        action_clip = 1.0            # raw policy outputs are clipped to +-action_clip before scaling
        # s per output unit of a lift-off timing offset (issue 13), 0: off. > 0 gives the policy one more
        # output, the last: every leg's lift-offs in the controller's schedule come round(delta_liftoff * a /
        # physics_dt) reference entries earlier (a < 0: later), touchdowns unchanged (action_spaces.py). At
        # most 20 entries at the clip (0.04 s at action_clip 1). To fine-tune a run into it:
        # scripts/extend_liftoff_checkpoint.py, then scripts/train_chunk.sh --finetune_from.
        delta_liftoff = 0.0
        # First-order low-pass on the applied residual, once per policy step: a = f a_prev + (1 - f) a_clip.
        # An exploring policy's residual is white noise at 100 Hz, which the 500 Hz controller passes on
        # to the feet as jerk; f = 0.5 is a time constant of 14 ms (cut-off ~11 Hz). 0 turns it off. The
        # filtered residual is the one observed (`last_actions`), so the policy sees the filter's state.
        residual_filter = 0.0

    class rewards:
        """Each term is `_reward_<name>` in locojump_env.py, multiplied by its scale and the policy dt."""

        class scales:
            # exp(-||x - x_ref||^2_R / sigma) against the reference itself, never x_ref + dx (see the env)
            # 5 (was 2.5) with sigma 0.001 (was 0.01): the evaluation measures position MSE, which the errors
            # of 2-7 cm make; exp(-e^2/0.01) is nearly flat there (a constant 1.4 cm lead that cuts held-out
            # position MSE by 31 % earned 0.7 % more reward). Held-out position MSE against the controller
            # alone after 288 iterations at 4096 references: -12 % with 2.5, -19 % with 5 (one seed each).
            tracking_pos = 5.0
            # max(0, 1 - ||p - p_ref||^2 / sigma_pos_sq): the evaluation's position MSE, linearly, on every axis
            # alike (off by default)
            tracking_pos_sq = 0.0
            tracking_rpy = 0.5
            tracking_lin_vel = 1.0
            tracking_ang_vel = 0.5
            contact_match = 0.2      # fraction of feet whose contact agrees with the reference
            alive = 0.2
            residual = -0.1          # ||a||^2 of the raw (unclipped, unscaled) action
            action_rate = -0.05      # ||a - a_prev||^2
            # sum tau^2, mean over the physics steps of the policy step. A jump's take-off needs
            # sum tau^2 ~ 1e4 N^2 m^2: at -1e-4 that cost ~1/s, as much as the tracking it buys, and the
            # cheapest policy jumped lower; at -1e-6 it only breaks ties between equal trackers.
            torques = -1e-6
            qp_failure = -1.0        # fraction of the physics steps whose QP was not solved
            termination = -200.0     # falls (not time-outs or finished references)
            # Events pay once, in the policy step that passes them, so their scale is the reward per event
            # divided by the policy dt (0.01 s): 50 -> 0.5 for an exact landing, as much as 0.2 s of
            # tracking_pos; completion 100 -> 1 per reference tracked to its end.
            landing = 50.0           # exp(-||p_com - p_d||^2 / sigma) at each planned touchdown
            lift_off_vel = 50.0      # exp(-||v_com - v_lo||^2 / sigma) at each planned lift-off
            completion = 100.0

        class tracking_weights:      # diagonal of R, per component
            # Position weighs x, y and z alike, as the report's position MSE does. With z weighted twice
            # (1, 1, 2), the first 4096-env GPU run traded x for z: held-out x +27 %, z -20 %, position
            # MSE +4 %. A CPU pilot with (1, 1, 1) tracked held-out position 9 % better than the
            # controller alone; one with (1, 1, 2) was 11 % worse (README, "Residual policy").
            pos = (1.0, 1.0, 1.0)
            rpy = (1.0, 1.0, 0.5)
            lin_vel = (1.0, 1.0, 1.0)
            ang_vel = (0.5, 0.5, 0.5)

        class tracking_sigma:        # exp(-e^2 / sigma): an error of sqrt(sigma) gives exp(-1)
            pos = 0.001              # 3.2 cm (see scales.tracking_pos)
            pos_sq = 0.01            # m^2: tracking_pos_sq falls linearly in e^2 to 0 at 10 cm
            rpy = 0.05               # 0.22 rad
            lin_vel = 0.25           # 0.5 m/s
            ang_vel = 1.0            # 1 rad/s
            landing = 0.01           # 10 cm from the planned landing point
            lift_off_vel = 0.25      # 0.5 m/s from the planned lift-off velocity

    class termination:
        # what a fall is (locojump.metrics.FallCriteria: tilt, base height, trunk contact); evaluate and
        # play measure falls with the same criteria
        fall = FallCriteria()
        reference_end_is_time_out = True  # a finished reference truncates (bootstraps), it is not a failure
        # Early termination on a lost reference (penalised as a fall): an episode whose COM is this far
        # from the reference, or whose roll or pitch is this far off, only teaches recovery the
        # controller cannot give. The baseline's landings miss by 5-24 cm. <= 0 turns a limit off;
        # evaluation turns both off (`for_evaluation`), so falls there are falls.
        max_position_error = 0.35         # m
        max_tilt_error_deg = 35.0

    class curriculum:
        """legged_gym-style levels over the library's references ordered by jump difficulty
        (`reference_difficulty`: distance, height and gap of its hardest jump). An env at level l draws
        its next reference from the easiest (l + 1) / levels of the library; a finished reference moves
        it up a level, a fall or a lost reference down one."""

        enabled = True
        levels = 10
        start_level = 2

    class domain_rand:
        """Drawn per env at each reset (pushes: during the episode); `for_evaluation` turns all off."""

        randomize_friction = True
        # Effective foot-ground friction per world; MuJoCo takes the max of the two geoms, so feet and
        # ground both get the sampled value.
        friction_range = (0.5, 1.25)
        # A payload on the 7.3 kg trunk (the robot weighs 16.1 kg) and its COM offset in the trunk frame;
        # the controller keeps planning with the nominal mass, as it would on a real robot.
        randomize_payload = True
        payload_mass_range = (-1.0, 2.0)      # kg
        payload_com_range = 0.02              # m, half-width per axis
        # Torque per unit of command, per joint (motor constant, gearbox losses, battery sag)
        randomize_motor_strength = True
        motor_strength_range = (0.9, 1.1)
        # Actuator delay per env, whole physics steps of 2 ms: the torque applied is the one commanded
        # that long before (motor drivers and the bus of a real Go2)
        randomize_torque_delay = True
        torque_delay_ms = (0.0, 10.0)
        # Base velocity kicks every push_interval_s (legged_gym's push_robots)
        push_robots = True
        push_interval_s = 3.0
        max_push_vel_xy = 0.3                 # m/s
        # The start state off the reference: uniform half-widths on the base velocity
        start_lin_vel = 0.1                   # m/s
        start_ang_vel = 0.2                   # rad/s

    class normalization:
        clip_observations = 100.0    # after building, before the policy's empirical normaliser

    class noise:
        """Measurement noise on the robot's state, drawn once per policy step: every observation term
        computed from one quantity (the rpy, its reference error and the horizon's relative angles) sees
        the same noisy value, as a state estimator's output would be."""

        add_noise = True
        noise_level = 1.0            # multiplies every scale below

        class scales:                # uniform half-widths per measured quantity (locojump_env.MeasuredState)
            com_pos = 0.01           # m (the base height and every position relative to the COM)
            rpy = 0.02               # rad
            lin_vel = 0.1            # m/s, world frame
            ang_vel = 0.2            # rad/s, body frame
            joint_pos = 0.01         # rad
            joint_vel = 1.5          # rad/s
            foot_pos = 0.005         # m, per foot and axis (on top of the COM's)

    def for_evaluation(self) -> None:
        """Measure the policy, not its training: no observation noise, no domain randomisation, no
        pushes, every episode from the reference's start, and no early termination on tracking error
        (a lost reference then ends in a fall or at the time-out, and is counted as such)."""
        self.noise.add_noise = False
        dr = self.domain_rand
        dr.randomize_friction = dr.randomize_payload = dr.randomize_motor_strength = dr.push_robots = False
        dr.randomize_torque_delay = False
        dr.start_lin_vel = dr.start_ang_vel = 0.0
        self.reference.random_start = False
        self.curriculum.enabled = False
        self.termination.max_position_error = 0.0
        self.termination.max_tilt_error_deg = 0.0
        # eager step math: an evaluation runs anywhere, often on a CPU, where inductor is slower (and
        # the numbers do not depend on it)
        self.env.compile_backend = None

    def sampler_config(self) -> SamplerConfig:
        """A validated copy of the sampler settings (`replace` runs its checks again after edits)."""
        return replace(self.reference.sampler)


class Go2LocoJumpPPOCfg(BaseConfig):
    """rsl-rl 5.5.1 OnPolicyRunner settings; `to_rsl_rl_dict` gives its train_cfg."""

    seed = 1

    class runner:
        experiment_name = "go2_locojump"
        run_name = ""
        num_steps_per_env = 24
        max_iterations = 1500        # GPU: about CAJun's budget at 4096 envs
        max_iterations_cpu = 30      # CPU: 8 envs x 24 steps x 30 iterations, about 2 minutes
        save_interval = 50
        logger = "tensorboard"
        check_for_nan = True
        init_at_random_ep_len = True

    class policy:
        actor_hidden_dims = [512, 256, 128]
        critic_hidden_dims = [512, 256, 128]
        activation = "elu"
        # In units of the residual scales. 0.5 on 24 dimensions at 100 Hz was ~5 m/s^2 of noise on the z
        # acceleration: the untrained policy then tracked far worse than the controller alone.
        init_std = 0.1
        zero_init_last_layer = True  # the untrained actor's mean is exactly 0: training starts at the controller
        obs_normalization = True

    class algorithm:
        num_learning_epochs = 5
        num_mini_batches = 4
        clip_param = 0.2
        gamma = 0.99
        lam = 0.95
        value_loss_coef = 1.0
        # No entropy bonus: training starts at a working controller, and every unit of exploration noise is
        # tracking error. With 0.005 the bonus outweighed that on 24 outputs: in a 300-iteration CPU pilot
        # (128 envs) the std grew from 0.10 to 0.13 and the policy's held-out tracking got worse than with 0.
        entropy_coef = 0.0
        learning_rate = 1.0e-3
        max_grad_norm = 1.0
        schedule = "adaptive"
        desired_kl = 0.01
        use_clipped_value_loss = True

    def to_rsl_rl_dict(self) -> dict[str, Any]:
        """The train_cfg dict OnPolicyRunner / PPO.construct_algorithm / MLPModel of rsl-rl 5.5.1 read."""
        r, p = self.runner, self.policy
        return {
            "seed": self.seed,
            "num_steps_per_env": r.num_steps_per_env,
            "save_interval": r.save_interval,
            "logger": r.logger,
            "check_for_nan": r.check_for_nan,
            "obs_groups": {"actor": ["policy"], "critic": ["policy", "critic"]},
            "algorithm": {"class_name": "PPO", **_to_dict(self.algorithm)},
            "actor": {
                "class_name": "MLPModel", "hidden_dims": list(p.actor_hidden_dims),
                "activation": p.activation, "obs_normalization": p.obs_normalization,
                "distribution_cfg": {"class_name": SYNC_FREE_GAUSSIAN, "init_std": p.init_std},
            },
            "critic": {
                "class_name": "MLPModel", "hidden_dims": list(p.critic_hidden_dims),
                "activation": p.activation, "obs_normalization": p.obs_normalization,
            },
        }


class Go2LocoJumpSagittalCfg(Go2LocoJumpCfg):
    """`go2_locojump_sagittal`: the same task with the sagittal action space, 10 policy outputs instead of
    24 (x, z, pitch and their rates; the front and hind feet's x and z, mirrored left/right)."""

    class control(Go2LocoJumpCfg.control):
        action_space = "sagittal"


class Go2LocoJumpSagittalPPOCfg(Go2LocoJumpPPOCfg):
    class runner(Go2LocoJumpPPOCfg.runner):
        experiment_name = "go2_locojump_sagittal"
