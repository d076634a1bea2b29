"""The fused stance QP's warm start (the previous solve's active set, tried by the polish before the interior
point): on slowly changing problems it gives the cold solve's optimum and is taken most of the time; a
wrong set falls back to exactly the cold solve; a reset or a swing / stance switch forgets the set."""

from __future__ import annotations

import pytest
import torch
from graph_safety import OpRecorder, graph_unsafe
from qp_instances import D64, F_MAX, KERNEL_ARGS, STANCE_CONSTANTS, stance_instances, stance_problem, stance_sequence

from locojump.controllers.centroidal_qp import CentroidalQPParams, build_centroidal_qp
from locojump.controllers.qp_solver import QPStatus, kkt_residual_parts
from locojump.controllers.stance_qp_kernel import _KINDS_PER_LEG, FusedStanceQP, WarmStart

SOLVED = int(QPStatus.SOLVED)
STANCE_SHIFT = 4 * _KINDS_PER_LEG  # an active-set word: 12 row bits per leg, then the stance legs
ROW_BITS = (1 << STANCE_SHIFT) - 1


def float32_args(inst: dict) -> list[torch.Tensor]:
    """FusedStanceQP.solve's arguments: the instances rounded to float32 (contact stays bool)."""
    return [inst[k].float() if inst[k].is_floating_point() else inst[k] for k in KERNEL_ARGS]


def rel_err(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """||x - ref||_inf / max(1, ||ref||_inf) per instance ([B,4,3] forces)."""
    x, ref = x.reshape(x.shape[0], -1).double(), ref.reshape(ref.shape[0], -1).double()
    return (x - ref).abs().amax(-1) / ref.abs().amax(-1).clamp(min=1.0)


def kkt(inst: dict, qp: FusedStanceQP) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Stationarity, primal feasibility and complementarity of build_centroidal_qp's problem (float64, on the
    float32-rounded data the kernel saw) at the kernel's forces and multipliers."""
    d = {k: v.float().double() if v.is_floating_point() else v for k, v in inst.items()}
    params = CentroidalQPParams(**{**STANCE_CONSTANTS, "f_max": torch.tensor(F_MAX, dtype=D64)})
    H, g, C, l, u = build_centroidal_qp(stance_problem(d), params)
    x = qp.forces.reshape(-1, 12).double()
    return kkt_residual_parts(H, g, C, l, u, x, qp.duals.double()[:, :C.shape[1]])


def stance_field(contact: torch.Tensor) -> torch.Tensor:
    """The stance-leg bits of an active-set word ([B] int64) for a [B,4] contact pattern."""
    legs = torch.tensor([1 << (STANCE_SHIFT + leg) for leg in range(4)], dtype=torch.int64)
    return (contact.long() * legs).sum(-1)


def same_solve(a: FusedStanceQP, b: FusedStanceQP, envs: torch.Tensor) -> bool:
    """Bit-identical forces, multipliers, status and iteration count on these envs."""
    return all(torch.equal(getattr(a, n)[envs], getattr(b, n)[envs])
               for n in ("forces", "duals", "status", "iterations"))


B_SEQ, STEPS = 256, 25


@pytest.fixture(scope="module")
def sequence_run() -> dict:
    """A warm and a cold solver along stance_sequence (B_SEQ envs, STEPS steps, 1 % leg switches per step),
    with what each step gave."""
    warm = FusedStanceQP(B_SEQ, "cpu", warm_start=True, **STANCE_CONSTANTS)
    cold = FusedStanceQP(B_SEQ, "cpu", **STANCE_CONSTANTS)
    steps = []
    prev_contact = prev_set = None
    for inst in stance_sequence(B_SEQ, STEPS, seed=21, switch_prob=0.01):
        args = float32_args(inst)
        previous_warm_set = warm.active_set.clone()
        warm.solve(*args)
        cold.solve(*args)
        contact = inst["contact"]
        steps.append(dict(
            inst=inst, warm_forces=warm.forces.clone(), cold_forces=cold.forces.clone(),
            warm_status=warm.status.clone(), cold_status=cold.status.clone(), outcome=warm.warm.clone(),
            iterations=warm.iterations.clone(), kkt=kkt(inst, warm), previous_warm_set=previous_warm_set,
            switched=None if prev_contact is None else (contact != prev_contact).any(-1),
            set_changed=None if prev_set is None else (cold.active_set != prev_set) & (prev_set != 0)
            & (cold.active_set != 0) & ((cold.active_set & ~ROW_BITS) == (prev_set & ~ROW_BITS)),
        ))
        prev_contact, prev_set = contact.clone(), cold.active_set.clone()
    return {"steps": steps}


def test_warm_start_gives_the_cold_optimum_along_slowly_changing_problems(sequence_run):
    """x within 1e-4 relative of the cold solve wherever both are SOLVED, KKT <= 1e-4, and the warm start is
    never worse: where the cold solve is SOLVED so is the warm one."""
    worst = worst_kkt = 0.0
    for t, step in enumerate(sequence_run["steps"]):
        assert ((step["warm_status"] == SOLVED) | (step["cold_status"] != SOLVED)).all(), f"step {t}"
        both = (step["warm_status"] == SOLVED) & (step["cold_status"] == SOLVED)
        err = rel_err(step["warm_forces"], step["cold_forces"])[both]
        worst = max(worst, float(err.max()))
        solved = step["warm_status"] == SOLVED
        stat, prim, comp = (v[solved] for v in step["kkt"])
        worst_kkt = max(worst_kkt, float(stat.max()), float(prim.max()), float(comp.max()))
    print(f"warm vs cold: max relative force difference {worst:.2e}, max KKT part {worst_kkt:.2e}")
    assert worst <= 1e-4 and worst_kkt <= 1e-4


def test_warm_start_is_taken_most_of_the_time_and_the_sequence_moves(sequence_run):
    """Hit rate over the solves with a stance leg after the first step; the sequence must also change active
    sets, switch legs and reject some tries, or the test would prove little."""
    outcomes = torch.zeros(len(WarmStart), dtype=torch.long)
    solves = changed = switched = 0
    for step in sequence_run["steps"][1:]:
        has_qp = step["inst"]["contact"].any(-1)
        outcomes += torch.bincount(step["outcome"][has_qp].long(), minlength=len(WarmStart))
        solves += int(has_qp.sum())
        changed += int(step["set_changed"].sum())
        switched += int((step["switched"] & has_qp).sum())
        # accepted: no interior point
        accepted = step["outcome"] == WarmStart.ACCEPTED
        assert (step["iterations"][accepted] == 0).all()
        assert (step["warm_status"][accepted] == SOLVED).all()
    hit_rate = float(outcomes[WarmStart.ACCEPTED]) / solves
    print(f"outcomes {outcomes.tolist()} of {solves} solves: hit rate {hit_rate:.3f}; active set changed in "
          f"{changed}, legs switched in {switched}")
    assert hit_rate >= 0.85
    assert changed >= 0.05 * solves  # a step that moves the active set (same legs) ...
    assert outcomes[WarmStart.REJECTED] > 0  # ... is not always caught by the corrections
    assert switched >= 0.005 * solves


def test_a_leg_switch_solves_cold(sequence_run):
    """The validity rule: a set made for other stance legs is not tried (the solve is the cold one)."""
    n = 0
    for step in sequence_run["steps"][1:]:
        switched = step["switched"] & (step["previous_warm_set"] != 0)
        assert (step["outcome"][switched] == WarmStart.NONE).all()
        assert torch.equal(step["warm_forces"][switched], step["cold_forces"][switched])
        n += int(switched.sum())
    assert n > 0


@pytest.fixture(scope="module")
def instances():
    """600 random instances with torque rows, their cold solve (no warm start at all) and its active sets."""
    inst = stance_instances(600, seed=22)
    cold = FusedStanceQP(600, "cpu", **STANCE_CONSTANTS)
    cold.solve(*float32_args(inst))
    assert (cold.status == SOLVED).all()
    return inst, cold


def warm_solve(inst: dict, warm_sets: torch.Tensor) -> FusedStanceQP:
    qp = FusedStanceQP(warm_sets.shape[0], "cpu", warm_start=True, **STANCE_CONSTANTS)
    qp.active_set.copy_(warm_sets)
    qp.solve(*float32_args(inst))
    return qp


def test_the_right_set_is_accepted_at_once(instances):
    inst, cold = instances
    qp = warm_solve(inst, cold.active_set)
    has_qp = inst["contact"].any(-1)
    verified = has_qp & (cold.active_set != 0)  # (a few ended in the interior point, without the polish)
    assert verified.float().mean() > 0.9
    assert (qp.warm[verified] == WarmStart.ACCEPTED).all() and (qp.iterations[verified] == 0).all()
    assert rel_err(qp.forces, cold.forces).max() <= 1e-4
    assert torch.equal(qp.active_set, torch.where(verified, cold.active_set, qp.active_set))


def test_a_wrong_set_falls_back_to_exactly_the_cold_solve(instances):
    """Random row bits of the right stance legs are tried; a rejected try leaves the cold solve bit for bit
    (the interior point from its start, then the polish), an accepted one (the corrections found the set)
    is the optimum. Random words that do not fit are not tried at all."""
    inst, cold = instances
    gen = torch.Generator().manual_seed(23)
    contact = inst["contact"]
    legs_rows = sum((contact[:, leg].long() * (((1 << _KINDS_PER_LEG) - 1) << (_KINDS_PER_LEG * leg)))
                    for leg in range(4))
    random_bits = torch.randint(0, 1 << 62, (600,), generator=gen, dtype=torch.int64)
    fitting = stance_field(contact) | (random_bits & legs_rows)
    qp = warm_solve(inst, fitting)
    has_qp = contact.any(-1)
    rejected = qp.warm == WarmStart.REJECTED
    accepted = qp.warm == WarmStart.ACCEPTED
    assert ((qp.warm != WarmStart.NONE) | ~has_qp).all()
    print(f"random fitting sets: {int(accepted.sum())} accepted, {int(rejected.sum())} rejected")
    assert rejected.sum() > 100
    assert same_solve(qp, cold, rejected)
    assert (qp.status == SOLVED).all()
    assert rel_err(qp.forces, cold.forces).max() <= 1e-4
    stat, prim, comp = kkt(inst, qp)
    assert max(float(stat.max()), float(prim.max()), float(comp.max())) <= 1e-4

    # one bit of the right set flipped (a row dropped or added)
    kinds = torch.randint(0, _KINDS_PER_LEG, (600,), generator=gen)
    weights = contact.float()
    weights[~has_qp] = 1.0
    stance_legs = torch.multinomial(weights, 1, generator=gen).flatten()
    flipped = cold.active_set ^ (has_qp.long() << (_KINDS_PER_LEG * stance_legs + kinds))
    qp = warm_solve(inst, torch.where(cold.active_set != 0, flipped, fitting))
    assert (qp.status == SOLVED).all() and rel_err(qp.forces, cold.forces).max() <= 1e-4
    assert same_solve(qp, cold, qp.warm == WarmStart.REJECTED)

    # words that do not fit: random bits everywhere (other stance legs), or rows of a leg in swing
    swing_row = has_qp.long() << (_KINDS_PER_LEG * (~contact).long().argmax(-1))  # kind 0 of the first swing leg
    swing_rows = torch.where((~contact).any(-1), stance_field(contact) | swing_row, random_bits)
    for words in (random_bits | (1 << 62), swing_rows):
        qp = warm_solve(inst, words)
        tried = qp.warm != WarmStart.NONE
        fits = ((words & ~ROW_BITS) == stance_field(contact)) & ((words & ROW_BITS & ~legs_rows) == 0)
        assert torch.equal(tried, fits & has_qp)
        assert same_solve(qp, cold, ~tried)
        assert (qp.status == SOLVED).all() and rel_err(qp.forces, cold.forces).max() <= 1e-4


def test_a_set_naming_an_absent_row_is_not_tried(instances):
    """Without torque rows the torque kinds are absent: a set naming one does not fit."""
    inst, _ = instances
    cold = FusedStanceQP(600, "cpu", **STANCE_CONSTANTS)
    cold.solve(*float32_args(inst)[:4])
    has_qp = inst["contact"].any(-1)
    first_leg = inst["contact"].long().argmax(-1)
    torque_bit = torch.ones(600, dtype=torch.int64) << (_KINDS_PER_LEG * first_leg + 6)  # _TAU_UP of joint 0
    qp = FusedStanceQP(600, "cpu", warm_start=True, **STANCE_CONSTANTS)
    qp.active_set.copy_(stance_field(inst["contact"]) | torque_bit)
    qp.solve(*float32_args(inst)[:4])
    assert (qp.warm == WarmStart.NONE).all()
    assert same_solve(qp, cold, has_qp)
    qp.solve(*float32_args(inst)[:4])  # now from its own sets
    assert ((qp.warm == WarmStart.ACCEPTED) | (cold.active_set == 0)).all()


def test_reset_forgets_the_sets_and_is_graph_safe(instances):
    inst, cold = instances
    args = float32_args(inst)
    qp = FusedStanceQP(600, "cpu", warm_start=True, **STANCE_CONSTANTS)
    qp.solve(*args)
    assert torch.equal(qp.active_set, cold.active_set)  # the first solve is the cold one
    assert (qp.warm == WarmStart.NONE).all()
    qp.solve(*args)
    second = qp.warm.clone()
    assert (second == WarmStart.ACCEPTED).float().mean() > 0.9
    mask = torch.zeros(600, dtype=torch.bool)
    mask[::3] = True
    index, rec = torch.tensor([1, 4]), OpRecorder()
    with rec:
        qp.reset_warm_start(index)
        qp.reset_warm_start(mask)
    assert not graph_unsafe(rec.ops)
    forgotten = mask.clone()
    forgotten[[1, 4]] = True
    assert (qp.active_set[forgotten] == 0).all() and torch.equal(qp.active_set[~forgotten], cold.active_set[~forgotten])
    qp.solve(*args)
    assert (qp.warm[forgotten] == WarmStart.NONE).all() and torch.equal(qp.warm[~forgotten], second[~forgotten])
    assert same_solve(qp, cold, forgotten)
    qp.reset_warm_start()
    assert (qp.active_set == 0).all()
    with pytest.raises(ValueError, match="reset mask"):
        qp.reset_warm_start(torch.zeros(5, dtype=torch.bool))
    # off (the default): no try even with sets in place, and the sets are still written
    off = FusedStanceQP(600, "cpu", **STANCE_CONSTANTS)
    off.active_set.copy_(cold.active_set)
    off.solve(*args)
    assert (off.warm == WarmStart.NONE).all() and same_solve(off, cold, torch.ones(600, dtype=torch.bool))
    assert torch.equal(off.active_set, cold.active_set)
