"""The fused Warp stance-QP kernels (one thread per env, FusedStanceQP; one block per env, TiledStanceQP; four
lanes per env, LanesStanceQP, whose CPU build has one lane) against proxsuite and the torch solver, on random
Go2 instances with active friction, force-bound and joint-torque rows; status reporting; the torch wrappers.
The tests taking `solver` run for all three."""

from __future__ import annotations

import pytest
import torch
import warp as wp
from graph_safety import OpRecorder, graph_unsafe
from proxsuite_oracle import proxsuite_solve
from qp_instances import (
    D64,
    F_MAX,
    F_MIN,
    KERNEL_ARGS,
    MASS,
    MU,
    STANCE_CONSTANTS,
    stance_instances,
    stance_problem,
)

from locojump.controllers.centroidal_qp import (
    ROWS_PER_LEG,
    CentroidalQPParams,
    build_centroidal_qp,
    solve_centroidal_qp,
)
from locojump.controllers.qp_solver import QPStatus, kkt_residual_parts, solve_qp
from locojump.controllers.stance_qp_kernel import (
    NUM_DUALS,
    FusedStanceQP,
    StanceQPParams,
    mat43f,
    mat123f,
    solve_stance_qp,
    stance_qp_kernel,
    vec12f,
    vec32f,
)
from locojump.controllers.stance_qp_lanes import LanesStanceQP, lanes_qp_kernel
from locojump.controllers.stance_qp_tiled import TiledStanceQP
from locojump.cuda_kernel_attributes import set_shared_memory_carveout

COST_SCALE = 1.0 / (MASS * 9.81) ** 2


def float32_rounded(inst: dict) -> dict:
    """The instances as the kernel sees them (float32), back in float64 for the references. Why: the
    reg-only curvature (~1e-8 per N) of A's null space turns a data rounding of 6e-8 into a force change
    of ~1e-5 relative, so the references must solve the rounded problem, not the float64 one."""
    return {k: v.float().double() if v.is_floating_point() else v for k, v in inst.items()}


def build(inst: dict, torque: bool = True, **overrides) -> tuple[torch.Tensor, ...]:
    """build_centroidal_qp of an instance set, with the constants of this file."""
    return build_centroidal_qp(stance_problem(inst, torque), qp_params(**overrides))


def qp_params(**overrides) -> CentroidalQPParams:
    """The torch QP's constants: this file's, overridable."""
    return CentroidalQPParams(**{**STANCE_CONSTANTS, "f_max": torch.tensor(F_MAX, dtype=D64), **overrides})


def solver_args(inst: dict, torque: bool = True, device: str = "cpu") -> list:
    """The arguments of FusedStanceQP.solve: float32 tensors (contact stays bool)."""
    args = [inst[k].to(device, torch.float32) if inst[k].is_floating_point() else inst[k].to(device)
            for k in KERNEL_ARGS]
    return args if torque else args[:4]


SOLVERS = {"fused": FusedStanceQP, "tiled": TiledStanceQP, "lanes": LanesStanceQP}


@pytest.fixture(scope="module", params=sorted(SOLVERS))
def solver(request) -> str:
    """Which kernel: "fused" (one thread per env), "tiled" (one block per env) or "lanes" (four lanes per env
    on CUDA, its one-lane build on the CPU)."""
    return request.param


def kernel_solve(inst: dict, torque: bool = True, solver: str = "fused", **overrides):
    """A FusedStanceQP (or TiledStanceQP) with this file's constants (overridable), after one solve."""
    qp = SOLVERS[solver](inst["contact"].shape[0], "cpu", **{**STANCE_CONSTANTS, **overrides})
    qp.solve(*solver_args(inst, torque))
    return qp


def objective(H: torch.Tensor, g: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    return 0.5 * torch.einsum("bi,bij,bj->b", x, H, x) + (g * x).sum(-1)


def rel_err(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """||x - ref||_inf / max(1, ||ref||_inf) per instance."""
    return (x - ref).abs().amax(-1) / ref.abs().amax(-1).clamp(min=1.0)


N_INSTANCES = 1500


@pytest.fixture(scope="module")
def torque_case(solver):
    """1500 instances with torque rows: (float64 data, QP of build_centroidal_qp, kernel, solve_qp float64)."""
    inst = float32_rounded(stance_instances(N_INSTANCES, seed=0))
    qp_data = build(inst)
    return inst, qp_data, kernel_solve(inst, solver=solver), solve_qp(*qp_data)


@pytest.fixture(scope="module")
def no_torque_case(solver):
    """The same without torque rows, with CAJun's weights and other bounds (constants other than the
    controller's), on other instances."""
    inst = float32_rounded(stance_instances(600, seed=1))
    kw = dict(mu=0.8, f_min=5.0, f_max=(120.0, 120.0, 100.0, 100.0), weights=(1.0, 1.0, 10.0, 10.0, 10.0, 1.0))
    qp_data = build(inst, torque=False, **{**kw, "f_max": torch.tensor(kw["f_max"], dtype=D64)})
    return inst, qp_data, kernel_solve(inst, torque=False, solver=solver, **kw), solve_qp(*qp_data)


def active_counts(inst: dict, qp_data: tuple, x: torch.Tensor, tol: float = 1e-6) -> dict[str, int]:
    """How many stance legs have a friction / f_max / f_min / torque row active at x, and how many
    instances have a torque row active."""
    H, g, C, l, u = qp_data
    B = x.shape[0]
    Cx = torch.einsum("bij,bj->bi", C, x)
    at_u = torch.isfinite(u) & ((Cx - u).abs() <= tol * (1 + u.abs()))
    at_l = torch.isfinite(l) & ((Cx - l).abs() <= tol * (1 + l.abs()))
    act = at_u | at_l
    stance = inst["contact"]
    legs = act[:, :20].view(B, 4, ROWS_PER_LEG) & stance.unsqueeze(-1)
    at_max = at_u[:, :20].view(B, 4, ROWS_PER_LEG)[..., 4] & stance
    at_min = at_l[:, :20].view(B, 4, ROWS_PER_LEG)[..., 4] & stance
    counts = {
        "instances": B,
        "stance_legs": int(stance.sum()),
        "legs_friction_active": int(legs[..., :4].any(-1).sum()),
        "legs_f_max_active": int(at_max.sum()),
        "legs_f_min_active": int(at_min.sum()),
        "instances_with_swing_leg": int((~stance).any(-1).sum()),
        "instances_in_flight": int((~stance).all(-1).sum()),
    }
    if C.shape[1] > 20:
        torque = act[:, 20:].view(B, 4, 3) & stance.unsqueeze(-1)
        counts["legs_torque_active"] = int(torque.any(-1).sum())
        counts["instances_torque_active"] = int(torque.any(-1).any(-1).sum())
    return counts


def test_instances_exercise_every_kind_of_row(torque_case, no_torque_case):
    for inst, qp_data, _, ref in (torque_case, no_torque_case):
        counts = active_counts(inst, qp_data, ref.x)
        print(counts)
        n_legs = counts["stance_legs"]
        assert counts["legs_friction_active"] > 0.3 * n_legs
        assert counts["legs_f_max_active"] > 0.05 * n_legs
        assert counts["legs_f_min_active"] > 0.05 * n_legs
        assert counts["instances_with_swing_leg"] > 0.3 * counts["instances"]
        assert counts["instances_in_flight"] >= 5
        if "legs_torque_active" in counts:
            assert counts["legs_torque_active"] > 0.3 * n_legs
            assert counts["instances_torque_active"] > 0.5 * counts["instances"]


@pytest.mark.parametrize("case", ["torque_case", "no_torque_case"])
def test_solves_everything_and_matches_proxsuite(case, solver, request):
    """x within 1e-4 relative of proxsuite wherever proxsuite reports SOLVED (eps_abs 1e-9 in Newton units),
    and an objective no worse than proxsuite's; where proxsuite does not report SOLVED, x is feasible and
    its objective no worse than the float64 torch solver's."""
    inst, (H, g, C, l, u), qp, ref = request.getfixturevalue(case)
    assert (qp.status == QPStatus.SOLVED).all()
    x = qp.forces.reshape(-1, 12).double()
    xs, solved = proxsuite_solve(H, g, C, l, u, cost_scale=COST_SCALE)
    xs = torch.from_numpy(xs)
    solved = torch.from_numpy(solved)
    err = rel_err(x, xs)
    print(f"{case}: proxsuite solved {int(solved.sum())}/{len(solved)}, max relative error "
          f"{float(err[solved].max()):.2e}")
    assert solved.float().mean() > 0.95
    assert err[solved].max() <= 1e-4
    # objective (cost-scaled units, O(1)) no worse than proxsuite's, beyond float32 rounding of x
    obj, obj_ref = objective(H, g, x), objective(H, g, xs)
    assert (obj[solved] <= obj_ref[solved] + 1e-7 * (1 + obj_ref[solved].abs())).all()
    if (~solved).any():
        _, prim, _ = kkt_residual_parts(H, g, C, l, u, x, torch.zeros_like(l))
        assert prim[~solved].max() <= 1e-4
        assert (obj[~solved] <= objective(H, g, ref.x)[~solved] + 1e-7).all()


def test_instances_where_the_interior_point_cycles_are_solved(solver):
    """Three random instances (of 36 384 tried) on which the Mehrotra iterate cycles: stationarity and
    feasibility converge while one row's s and lam go round ~1e-2, so the polish, gated on complementarity,
    never ran and the solve ended at max_iter (MAX_ITER) with forces 20 %, 1.6 % and 0.4 % off proxsuite's.
    The polish is now tried from iteration _POLISH_LATE whatever the complementarity: SOLVED, and proxsuite's
    answer."""
    for seed, n, idx in ((1, 2000, [1276]), (2, 16384, [1197, 2382])):
        inst = float32_rounded({k: v[idx] for k, v in stance_instances(n, seed=seed).items()})
        H, g, C, l, u = build(inst)
        qp = kernel_solve(inst, solver=solver)
        xs, solved = proxsuite_solve(H, g, C, l, u, cost_scale=COST_SCALE)
        assert solved.all()
        assert (qp.status == QPStatus.SOLVED).all(), (seed, idx, qp.status.tolist())
        assert rel_err(qp.forces.reshape(-1, 12).double(), torch.from_numpy(xs)).max() <= 1e-4


@pytest.mark.parametrize("case", ["torque_case", "no_torque_case"])
def test_kkt_of_the_float32_output(case, solver, request):
    """The KKT residual of build_centroidal_qp's problem (float64) at the kernel's float32 forces and
    multipliers: stationarity ||H x + g + C^T y||, primal feasibility and complementarity, each <= 1e-4
    (absolute, in the QP's cost-scaled units where g is O(1))."""
    inst, (H, g, C, l, u), qp, _ = request.getfixturevalue(case)
    x = qp.forces.reshape(-1, 12).double()
    y = qp.duals.double()[:, :C.shape[1]]
    stat, prim, comp = kkt_residual_parts(H, g, C, l, u, x, y)
    print(f"{case}: KKT stationarity {float(stat.max()):.2e}, primal {float(prim.max()):.2e}, "
          f"complementarity {float(comp.max()):.2e}")
    assert stat.max() <= 1e-4 and prim.max() <= 1e-4 and comp.max() <= 1e-4
    assert torch.isfinite(qp.duals).all()


@pytest.mark.parametrize("case", ["torque_case", "no_torque_case"])
def test_agrees_with_the_torch_solver(case, solver, request):
    inst, _, qp, ref = request.getfixturevalue(case)
    assert (ref.status == QPStatus.SOLVED).all()
    err = rel_err(qp.forces.reshape(-1, 12).double(), ref.x)
    print(f"{case}: max relative difference to solve_qp (float64) {float(err.max()):.2e}")
    assert err.max() <= 1e-4


def test_agrees_with_solve_centroidal_qp(torque_case):
    """The whole torch path (build_centroidal_qp + solve_qp, float64, swing legs zeroed) on the same data."""
    inst, _, qp, _ = torque_case
    sol = solve_centroidal_qp(stance_problem(inst), qp_params())
    assert (sol.status == QPStatus.SOLVED).all()
    assert rel_err(qp.forces.reshape(-1, 12).double(), sol.forces.reshape(-1, 12)).max() <= 1e-4


def test_swing_legs_are_exactly_zero_and_bounds_hold(torque_case):
    inst, _, qp, _ = torque_case
    stance = inst["contact"]
    assert (qp.forces[~stance] == 0.0).all()
    f = qp.forces.double()[stance]
    fmax = torch.tensor(F_MAX, dtype=D64).expand_as(stance)[stance]
    assert (f[:, 2] >= F_MIN - 1e-4).all() and (f[:, 2] <= fmax + 1e-4).all()
    assert (f[:, :2].abs() <= MU * f[:, 2:] + 1e-4).all()
    tau = torch.einsum("blij,blj->bli", inst["torque_map_blocks"], qp.forces.double()).reshape(-1, 12)
    lo = inst["torque_lower"].clamp(max=0.0)
    hi = inst["torque_upper"].clamp(min=0.0)
    on = stance.repeat_interleave(3, dim=-1)
    assert (tau[on] >= lo[on] - 1e-4).all() and (tau[on] <= hi[on] + 1e-4).all()


def test_flight_phase_is_solved_with_zero_forces(solver):
    inst = float32_rounded(stance_instances(4, seed=2))
    inst["contact"][:] = False
    qp = kernel_solve(inst, solver=solver)
    assert (qp.status == QPStatus.SOLVED).all()
    assert (qp.iterations == 0).all()
    assert (qp.forces == 0.0).all()


def test_non_finite_input_is_invalid_with_zero_forces(solver):
    inst = float32_rounded(stance_instances(8, seed=3))
    inst["contact"][:] = True
    nan, inf = float("nan"), float("inf")
    inst["foot_pos_rel"][0, 1, 2] = nan
    inst["desired_acc"][1, 4] = inf
    inst["inertia_world"][2, 0, 1] = nan
    inst["torque_lower"][3, 7] = nan
    inst["torque_map_blocks"][4, 2, 1, 0] = inf
    inst["foot_pos_rel"][5, 3, 0] = -inf
    inst["torque_upper"][6, 2] = inf  # an infinite bound is no bound: valid
    qp = kernel_solve(inst, solver=solver)
    assert qp.status.tolist() == [QPStatus.INVALID_INPUT] * 6 + [QPStatus.SOLVED] * 2
    assert torch.isfinite(qp.forces).all() and torch.isfinite(qp.duals).all()
    assert (qp.forces[:6] == 0.0).all()
    alone = kernel_solve({k: v[7:] for k, v in inst.items()}, solver=solver)  # the valid ones do not see the others
    assert torch.equal(alone.forces[0], qp.forces[7])


def test_infeasible_legs_are_reported(solver):
    """A stance leg whose joints may give no torque at all cannot push f_min; f_min > f_max on a leg."""
    inst = float32_rounded(stance_instances(6, seed=4))
    inst["contact"][:] = True
    inst["torque_lower"][0, 0:3] = 0.0
    inst["torque_upper"][0, 0:3] = 0.0
    inst["torque_lower"][1, 6:9] = -0.05  # RL: 0.05 N m per joint holds far less than f_min
    inst["torque_upper"][1, 6:9] = 0.05
    qp = kernel_solve(inst, solver=solver)
    assert qp.status[:2].tolist() == [QPStatus.PRIMAL_INFEASIBLE] * 2
    assert (qp.status[2:] == QPStatus.SOLVED).all()
    assert (qp.iterations[:2] < 20).all()  # found early, not at the end of the budget
    assert torch.isfinite(qp.forces).all()
    inst["contact"][3:, 3] = False
    qp = kernel_solve(inst, solver=solver, f_min=(10.0, 10.0, 10.0, 200.0))  # above f_max of leg RR
    assert (qp.status[:3] == QPStatus.PRIMAL_INFEASIBLE).all()
    assert (qp.status[3:] == QPStatus.SOLVED).all()
    assert (qp.forces[:3] == 0.0).all()


def test_constants_and_shapes_are_validated(solver):
    cls = SOLVERS[solver]
    with pytest.raises(ValueError):
        cls(4, mass=-1.0)
    with pytest.raises(ValueError):
        cls(4, mass=MASS, weights=(1.0, 1.0, 1.0))
    with pytest.raises(ValueError):
        cls(4, mass=MASS, f_max=(100.0, 100.0))
    qp = cls(4, mass=MASS)
    args = solver_args(float32_rounded(stance_instances(3, seed=0)))
    with pytest.raises(ValueError):
        qp.solve(*args)  # 3 instances for 4 environments
    args = solver_args(float32_rounded(stance_instances(4, seed=0)))
    with pytest.raises(ValueError):
        qp.solve(*args[:5])  # torque map without bounds


@wp.kernel(enable_backward=False)
def _direct_kernel(params: StanceQPParams, feet: wp.array(dtype=mat43f), contact: wp.array(dtype=wp.vec4i),
                   acc: wp.array2d(dtype=wp.float32), inertia: wp.array(dtype=wp.mat33),
                   blocks: wp.array(dtype=mat123f), lower: wp.array(dtype=vec12f), upper: wp.array(dtype=vec12f),
                   forces: wp.array(dtype=mat43f), status: wp.array(dtype=wp.int32), duals: wp.array(dtype=vec32f)):
    """solve_stance_qp called from a kernel of another module, the way a larger fused kernel would."""
    b = wp.tid()
    sol = solve_stance_qp(params, feet[b], contact[b], wp.vec3(acc[b, 0], acc[b, 1], acc[b, 2]),
                          wp.vec3(acc[b, 3], acc[b, 4], acc[b, 5]), inertia[b], 1, blocks[b], lower[b], upper[b])
    forces[b] = sol.forces
    status[b] = sol.status
    duals[b] = sol.duals


def test_wp_func_and_kernel_give_the_class_answer_in_place():
    inst = float32_rounded(stance_instances(64, seed=5))
    args = solver_args(inst)
    B = 64
    qp = FusedStanceQP(B, "cpu", **STANCE_CONSTANTS)
    forces, status = qp.solve(*args)
    assert forces is qp.forces and status is qp.status
    ptrs = (forces.data_ptr(), status.data_ptr(), qp.duals.data_ptr())
    first = forces.clone()

    # the module's kernel launched by hand
    out_f = wp.zeros((B, 4), dtype=wp.vec3)
    out_s = wp.zeros(B, dtype=wp.int64)
    out_i = wp.zeros(B, dtype=wp.int32)
    out_y = wp.zeros((B, NUM_DUALS), dtype=wp.float32)
    out_set = wp.zeros(B, dtype=wp.int64)
    out_w = wp.zeros(B, dtype=wp.int32)
    wp.launch(stance_qp_kernel, dim=B, inputs=[
        qp.params, wp.from_torch(args[0], dtype=wp.vec3), wp.from_torch(args[1]), wp.from_torch(args[2]),
        wp.from_torch(args[3], dtype=wp.mat33), 1, wp.from_torch(args[4], dtype=wp.mat33),
        wp.from_torch(args[5]), wp.from_torch(args[6]), 0, out_set, out_f, out_s, out_i, out_y, out_w])
    assert torch.equal(wp.to_torch(out_f), forces) and torch.equal(wp.to_torch(out_s), status)
    assert torch.equal(wp.to_torch(out_y), qp.duals) and torch.equal(wp.to_torch(out_i), qp.iterations)
    assert torch.equal(wp.to_torch(out_set), qp.active_set) and torch.equal(wp.to_torch(out_w), qp.warm)

    # the wp.func from a kernel of this module (per-leg blocks stacked as a 12 x 3 matrix)
    f2 = wp.zeros(B, dtype=mat43f)
    s2 = wp.zeros(B, dtype=wp.int32)
    y2 = wp.zeros(B, dtype=vec32f)
    wp.launch(_direct_kernel, dim=B, inputs=[
        qp.params, wp.from_torch(args[0].contiguous(), dtype=mat43f), wp.from_torch(args[1].int(), dtype=wp.vec4i),
        wp.from_torch(args[2]), wp.from_torch(args[3], dtype=wp.mat33),
        wp.from_torch(args[4].reshape(B, 12, 3).contiguous(), dtype=mat123f),
        wp.from_torch(args[5], dtype=vec12f), wp.from_torch(args[6], dtype=vec12f), f2, s2, y2])
    torch.testing.assert_close(wp.to_torch(f2).reshape(B, 4, 3), forces, atol=1e-5, rtol=1e-6)
    assert torch.equal(wp.to_torch(s2).long(), status)

    # a second call with other data writes into the same tensors
    inst2 = float32_rounded(stance_instances(64, seed=6))
    forces2, status2 = qp.solve(*solver_args(inst2))
    assert (forces2.data_ptr(), status2.data_ptr(), qp.duals.data_ptr()) == ptrs
    assert not torch.equal(forces2, first)
    assert torch.equal(forces2, kernel_solve(inst2).forces)


def test_solve_dispatches_no_torch_op(solver):
    """With float32 contiguous inputs on its device, solve() is one warp launch: no torch op at all, so
    nothing that could sync with the host or copy host data under CUDA graph capture."""
    inst = float32_rounded(stance_instances(8, seed=7))
    args = solver_args(inst)
    qp = SOLVERS[solver](8, "cpu", mass=MASS)
    for a in (args, args[:4]):
        rec = OpRecorder()
        with rec:
            qp.solve(*a)
        assert not graph_unsafe(rec.ops)
        assert rec.ops == []


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu_and_replays_in_a_cuda_graph(solver):
    """The kernel on CUDA gives the CPU's answers (the tiled one with 32 lanes a block against one lane: the
    same iterations, the sums in another order), and replays in a CUDA graph as it runs eagerly."""
    B = 2048
    inst = float32_rounded(stance_instances(B, seed=8))
    cpu = kernel_solve(inst, solver=solver)
    static = solver_args(inst, device="cuda")
    qp = SOLVERS[solver](B, "cuda", **STANCE_CONSTANTS)
    qp.solve(*static)
    torch.cuda.synchronize()
    assert torch.equal(qp.status.cpu(), cpu.status)
    torch.testing.assert_close(qp.forces.cpu(), cpu.forces, atol=1e-4, rtol=1e-5)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        qp.solve(*static)
    inst2 = float32_rounded(stance_instances(B, seed=9))
    for dst, src in zip(static, solver_args(inst2, device="cuda"), strict=True):
        dst.copy_(src)
    graph.replay()
    torch.cuda.synchronize()
    replayed = qp.forces.clone()
    eager = SOLVERS[solver](B, "cuda", **STANCE_CONSTANTS)
    eager.solve(*solver_args(inst2, device="cuda"))
    assert torch.equal(replayed, eager.forces)
    assert (eager.status == QPStatus.SOLVED).all()


def test_the_tiled_register_cap_is_checked():
    for bad in (16, 256, 128.0, True):
        with pytest.raises(ValueError, match="max_registers must be an integer 32 .. 255"):
            TiledStanceQP(4, max_registers=bad, mass=MASS)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_register_capped_tiled_kernel_gives_the_cpu_answers():
    """The tiled kernel under a register cap (more spills, the same code) gives the CPU's answers too."""
    B = 2048
    inst = float32_rounded(stance_instances(B, seed=8))
    cpu = kernel_solve(inst, solver="tiled")
    qp = TiledStanceQP(B, "cuda", max_registers=128, **STANCE_CONSTANTS)
    qp.solve(*solver_args(inst, device="cuda"))
    torch.cuda.synchronize()
    assert torch.equal(qp.status.cpu(), cpu.status)
    torch.testing.assert_close(qp.forces.cpu(), cpu.forces, atol=1e-4, rtol=1e-5)


def test_lanes_cpu_build_reproduces_the_fused_solver():
    """The lanes kernel runs solve_stance_qp's algorithm step for step; only its Newton systems are solved
    through the wrench (Woodbury) instead of one 12 x 12 Cholesky. So on random instances it takes the same
    iterations to the same active sets, with the forces equal to rounding."""
    inst = float32_rounded(stance_instances(1000, seed=3))
    fused = kernel_solve(inst, solver="fused")
    lanes = kernel_solve(inst, solver="lanes")
    assert torch.equal(lanes.status, fused.status)
    assert torch.equal(lanes.iterations, fused.iterations)
    assert torch.equal(lanes.active_set, fused.active_set)
    assert (fused.active_set != 0).float().mean() > 0.9   # the polish verified most sets (they are compared)
    assert rel_err(lanes.forces.reshape(-1, 12).double(), fused.forces.reshape(-1, 12).double()).max() < 1e-6


def test_lanes_options_are_checked():
    with pytest.raises(ValueError, match="needs reg > 0"):
        LanesStanceQP(4, **{**STANCE_CONSTANTS, "reg": 0.0})
    with pytest.raises(ValueError, match="lanes must be 1 on the CPU"):
        LanesStanceQP(4, lanes=4, **STANCE_CONSTANTS)
    with pytest.raises(ValueError, match=r"lanes must be 1 \(the CPU build\), 2 .* or 4"):
        lanes_qp_kernel(3)
    for bad in (16, 256, 128.0, True):
        with pytest.raises(ValueError, match="max_registers must be an integer 32 .. 255"):
            lanes_qp_kernel(4, bad)
    with pytest.raises(ValueError, match="smem_spill_blocks must be an integer 1 .. 32"):
        lanes_qp_kernel(4, smem_spill_blocks=0)
    with pytest.raises(ValueError, match="not both"):
        lanes_qp_kernel(4, 128, 8)
    with pytest.raises(ValueError, match="carveout is a CUDA attribute"):
        LanesStanceQP(4, shared_memory_carveout=0, **STANCE_CONSTANTS)
    for bad in (-2, 101, 50.0, True):
        with pytest.raises(ValueError, match="carveout must be an int percent from 0 to 100, or -1"):
            set_shared_memory_carveout(None, "cpu", 1, bad)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_lanes_launch_layout_changes_no_answer():
    """Threads per block and the L1 / shared-memory split place the same lanes' work differently on the GPU:
    every status, iteration count and force is the default launch's, bit for bit."""
    B = 4096
    inst = float32_rounded(stance_instances(B, seed=9))
    args = solver_args(inst, device="cuda")
    ref = LanesStanceQP(B, "cuda", **STANCE_CONSTANTS)
    ref.solve(*args)
    ref_out = [t.clone() for t in (ref.forces, ref.status, ref.iterations, ref.duals)]
    for block_dim, carveout in ((32, -1), (64, 100), (256, 0)):
        qp = LanesStanceQP(B, "cuda", block_dim=block_dim, shared_memory_carveout=carveout, **STANCE_CONSTANTS)
        qp.solve(*args)
        for got, want in zip((qp.forces, qp.status, qp.iterations, qp.duals), ref_out, strict=True):
            assert torch.equal(got, want), (block_dim, carveout)
