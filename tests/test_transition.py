"""Acceptance tests of the transition NLP (report eq. 5/6): CasADi single shooting against the batched
torch solver, with every boundary and path check done independently by the closed-form propagation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from locojump.assets.go2_description import GRAVITY
from locojump.reference.transition import TransitionConfig, min_norm_coeffs, propagate, solve_transition
from locojump.reference.transition_batched import solve_transitions_batched

N_CASES = 200
BOUNDARY_TOL = 1e-6


def landing_cases(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Landing states (falling at 0.3-1.5 m/s, moving forward) and trot start states at 0.30 m."""
    rng = np.random.default_rng(seed)
    u = rng.uniform
    s0 = np.stack([np.zeros(n), u(0.25, 0.34, n), u(0.0, 1.5, n), u(-1.5, -0.3, n)], 1)
    s_d = np.stack([u(0.1, 0.6, n), u(0.29, 0.31, n), u(0.0, 1.2, n), np.zeros(n)], 1)
    return s0, s_d


def boundary_error(coeffs: np.ndarray, t_f: float, s0: np.ndarray, s_d: np.ndarray) -> float:
    """max |s(t_f) - s_d| by the closed form, not by the solver's own integrator."""
    p, v, _ = propagate(coeffs, s0, np.array([t_f]))
    return float(np.abs(np.concatenate([p[0], v[0]]) - s_d).max())


def path_margin(coeffs: np.ndarray, t_f: float, s0: np.ndarray, cfg: TransitionConfig) -> dict[str, float]:
    """Worst violation of each path constraint on a fine grid, minus what the check-point discretisation
    allows: a function >= 0 at two points h apart dips at most h^2/8 max|f''| between them."""
    t = np.linspace(0.0, t_f, 4001)
    p, _, a = propagate(coeffs, s0, t)
    f_z = a[:, 1] + GRAVITY
    k = np.arange(coeffs.shape[0])
    d2f = sum(coeffs[i, 1] * i * (i - 1) * t ** max(i - 2, 0) for i in k if i >= 2) if k.size > 2 else 0.0 * t
    h = t_f / (cfg.n_check - 1)
    slack_f = h**2 / 8 * np.max(np.abs(d2f)) + 1e-7
    slack_z = h**2 / 8 * np.max(np.abs(a[:, 1])) + 1e-9
    return {
        "z_min": float(np.max(cfg.z_min - p[:, 1]) - slack_z),
        "z_max": float(np.max(p[:, 1] - cfg.z_max) - slack_z),
        "F_z": float(np.max(-f_z) - slack_f),
    }


def free_profile_violates(s0: np.ndarray, s_d: np.ndarray, t_f: float, cfg: TransitionConfig) -> bool:
    """Whether the least-cost profile without path constraints breaks them at the check points."""
    d, _ = min_norm_coeffs(s0, s_d, t_f, cfg.degree)
    tau = np.linspace(0.0, 1.0, cfg.n_check)
    coeffs = d / t_f ** np.arange(cfg.degree + 1)[:, None]
    p, _, a = propagate(coeffs, s0, tau * t_f)
    z = p[1:-1, 1]
    return bool(np.any(a[:, 1] + GRAVITY < -1e-9) or np.any(z < cfg.z_min) or np.any(z > cfg.z_max))


@pytest.fixture(scope="module")
def cubic_results():
    cfg = TransitionConfig()
    s0, s_d = landing_cases(N_CASES, seed=0)
    ref = [solve_transition(a, b, cfg) for a, b in zip(s0, s_d, strict=True)]
    bat = solve_transitions_batched(torch.as_tensor(s0), torch.as_tensor(s_d), cfg)
    return cfg, s0, s_d, ref, bat


def test_casadi_meets_boundary_states(cubic_results):
    _, s0, s_d, ref, _ = cubic_results
    errs = [boundary_error(r.coeffs, r.t_f, a, b) for r, a, b in zip(ref, s0, s_d, strict=True)]
    assert max(errs) < BOUNDARY_TOL
    for r in ref:
        assert np.all(np.isfinite(r.coeffs)) and np.isfinite(r.cost) and r.cost > 0


def test_batched_matches_casadi_on_200_cases(cubic_results):
    cfg, s0, s_d, ref, bat = cubic_results
    assert bool(bat.feasible.all())
    cost_ref = np.array([r.cost for r in ref])
    t_f_ref = np.array([r.t_f for r in ref])
    rel = np.abs(bat.cost.numpy() - cost_ref) / cost_ref
    assert rel.max() < 1e-4, f"worst relative cost gap {rel.max():.2e} in case {rel.argmax()}"
    assert np.abs(bat.t_f.numpy() - t_f_ref).max() < 1e-3
    coeffs = bat.coeffs.numpy()
    errs = [boundary_error(coeffs[i], float(bat.t_f[i]), s0[i], s_d[i]) for i in range(N_CASES)]
    assert max(errs) < BOUNDARY_TOL
    # the batch must include cases where the path constraints shape the answer, or the QP path is untested
    active = sum(free_profile_violates(s0[i], s_d[i], t_f_ref[i], cfg) for i in range(N_CASES))
    assert active >= 5, f"only {active} cases with active path constraints"
    # and some at the t_f_min bound, where the 1-D refinement has to stop at the edge of its grid
    assert np.sum(t_f_ref < cfg.t_f_min + 1e-6) >= 1


def test_cost_is_the_force_integral(cubic_results):
    """The reported cost is int ||F||^2 dt of the returned coefficients (trapezoid on a fine grid)."""
    _, s0, _, ref, _ = cubic_results
    for r, a in zip(ref[:20], s0[:20], strict=True):
        t = np.linspace(0.0, r.t_f, 20001)
        _, _, acc = propagate(r.coeffs, a, t)
        f2 = np.sum((acc + np.array([0.0, GRAVITY])) ** 2, axis=1)
        assert np.trapezoid(f2, t) == pytest.approx(r.cost, rel=1e-6)


def test_path_constraints_hold_on_a_fine_grid(cubic_results):
    cfg, s0, _, ref, bat = cubic_results
    coeffs = bat.coeffs.numpy()
    for i in range(N_CASES):
        for c, t_f in ((ref[i].coeffs, ref[i].t_f), (coeffs[i], float(bat.t_f[i]))):
            margin = path_margin(c, t_f, s0[i], cfg)
            assert max(margin.values()) <= 0.0, (i, margin)
            assert cfg.t_f_min - 1e-9 <= t_f <= cfg.t_f_max + 1e-9


def test_sample_is_consistent(cubic_results):
    _, s0, s_d, ref, bat = cubic_results
    r = ref[3]
    t = np.linspace(0.0, r.t_f, 201)
    p, v, a = r.sample(t)
    np.testing.assert_allclose(np.r_[p[0], v[0]], s0[3], atol=1e-12)
    np.testing.assert_allclose(np.r_[p[-1], v[-1]], s_d[3], atol=BOUNDARY_TOL)
    np.testing.assert_allclose(np.gradient(v, t, axis=0)[1:-1], a[1:-1], atol=1e-3 * np.abs(a).max())
    np.testing.assert_allclose(np.gradient(p, t, axis=0)[1:-1], v[1:-1], atol=1e-3 * np.abs(v).max())
    with pytest.raises(ValueError, match="t_f"):
        r.sample(np.array([r.t_f + 0.1]))
    tb = torch.linspace(0.0, 1.0, 50, dtype=torch.float64)[None] * bat.t_f[:, None]
    pb, vb, ab = bat.sample(tb)
    assert pb.shape == (N_CASES, 50, 2)
    for i in (0, 3, 77):
        pn, vn, an = propagate(bat.coeffs[i].numpy(), s0[i], tb[i].numpy())
        np.testing.assert_allclose(pb[i].numpy(), pn, atol=1e-12)
        np.testing.assert_allclose(ab[i].numpy(), an, atol=1e-9)


def test_higher_degree_agrees_and_is_no_worse():
    cfg5, cfg3 = TransitionConfig(degree=5), TransitionConfig()
    s0, s_d = landing_cases(60, seed=1)
    # keep the cases whose cubic answer has active path constraints (there the extra freedom matters),
    # topped up with ordinary ones
    t3 = [solve_transition(a, b, cfg3) for a, b in zip(s0, s_d, strict=True)]
    act = [i for i in range(60) if free_profile_violates(s0[i], s_d[i], t3[i].t_f, cfg3)]
    idx = (act + [i for i in range(60) if i not in act])[:20]
    assert len(act) >= 3
    s0, s_d = s0[idx], s_d[idx]
    ref = [solve_transition(a, b, cfg5) for a, b in zip(s0, s_d, strict=True)]
    bat = solve_transitions_batched(torch.as_tensor(s0), torch.as_tensor(s_d), cfg5)
    assert bat.coeffs.shape == (20, 6, 2) and bool(bat.feasible.all())
    cost_ref = np.array([r.cost for r in ref])
    assert (np.abs(bat.cost.numpy() - cost_ref) / cost_ref).max() < 1e-4
    assert np.abs(bat.t_f.numpy() - np.array([r.t_f for r in ref])).max() < 1e-3
    for i, r in enumerate(ref):
        assert boundary_error(r.coeffs, r.t_f, s0[i], s_d[i]) < BOUNDARY_TOL
        assert boundary_error(bat.coeffs[i].numpy(), float(bat.t_f[i]), s0[i], s_d[i]) < BOUNDARY_TOL
        assert max(path_margin(r.coeffs, r.t_f, s0[i], cfg5).values()) <= 0.0
        assert r.cost <= t3[idx[i]].cost * (1 + 1e-7)  # a quintic contains every cubic


def test_infeasible_requests():
    cfg = TransitionConfig()
    falling = (np.array([0.0, 0.30, 0.0, 0.0]), np.array([0.2, 0.20, 0.0, -3.0]))  # needs F_z < 0
    too_high = (np.array([0.0, 0.30, 0.0, 0.0]), np.array([0.2, 0.60, 0.0, 0.0]))  # above z_max
    ok = (np.array([0.0, 0.30, 1.0, -1.0]), np.array([0.3, 0.30, 0.0, 0.0]))
    with pytest.raises(ValueError, match="Infeasible|F_z|z_m"):
        solve_transition(*falling, cfg)
    with pytest.raises(ValueError, match="s_d COM height .* outside the band"):
        solve_transition(*too_high, cfg)
    s0 = torch.as_tensor(np.stack([falling[0], too_high[0], ok[0]]))
    s_d = torch.as_tensor(np.stack([falling[1], too_high[1], ok[1]]))
    bat = solve_transitions_batched(s0, s_d, cfg)
    assert bat.feasible.tolist() == [False, False, True]
    assert torch.isinf(bat.cost[:2]).all() and torch.isnan(bat.t_f[:2]).all()
    assert float(bat.cost[2]) == pytest.approx(solve_transition(*ok, cfg).cost, rel=1e-6)


def test_input_validation_and_silence(capfd):
    cfg = TransitionConfig()
    good = np.array([0.0, 0.3, 0.5, -0.5])
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        solve_transition(good[:3], good, cfg)
    with pytest.raises(ValueError, match="finite"):
        solve_transition(good, np.array([0.1, np.nan, 0.0, 0.0]), cfg)
    with pytest.raises(ValueError, match="s0 COM height"):
        solve_transition(np.array([0.0, 0.05, 0.0, 0.0]), good, cfg)
    with pytest.raises(ValueError, match=r"\[B, 4\]"):
        solve_transitions_batched(torch.zeros(3), torch.zeros(3), cfg)
    with pytest.raises(ValueError, match="non-finite"):
        solve_transitions_batched(torch.full((2, 4), float("nan")), torch.zeros(2, 4), cfg)
    with pytest.raises(ValueError, match="z_min < z_max"):
        TransitionConfig(z_min=0.5, z_max=0.4)
    with pytest.raises(ValueError, match="t_f_min < t_f_max"):
        TransitionConfig(t_f_min=0.0)
    capfd.readouterr()
    solve_transition(good, np.array([0.3, 0.3, 0.5, 0.0]), cfg)
    out, err = capfd.readouterr()
    assert "Ipopt" not in out + err and "EXIT" not in out + err
