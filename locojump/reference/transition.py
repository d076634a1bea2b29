"""Transition NLP of the report (eq. 5/6): the cheapest point-mass force profile from a landing state
to the start state of the next motion primitive, solved by single shooting in CasADi with Ipopt.

Model (sagittal plane): state s = [p_x, p_z, v_x, v_z], control the ground-force acceleration
F(t) = sum_k F_k t^k, dynamics p' = v, v' = F(t) - g e_z. We minimise int_0^{t_f} ||F||^2 dt over the
coefficients and t_f, with s(0) = s0, s(t_f) = s_d, a COM height band and F_z >= 0 (the ground only
pushes) at check points, and t_f in [t_f_min, t_f_max].

Internally the force is written in normalised time tau = t / t_f as F = sum_k d_k tau^k, i.e.
d_k = F_k t_f^k. The raw monomial coefficients F_k span orders of magnitude (t_f^-k) and make Ipopt's
steps badly scaled; the d_k are all of the order of an acceleration. In this basis the terminal
conditions are linear, A d = b(t_f), and the cost is t_f d^T H d with H the Hilbert matrix, which is
what the closed-form helpers below (shared with the batched torch solver) exploit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from locojump.assets.go2_description import GRAVITY

STATE_DIM = 4
_TERMINAL_TOL = 1e-6  # the boundary state must be met this well by the closed form, else we refuse
_PATH_TOL = 1e-7      # slack allowed on the path constraints at the check points when verifying


def _default_ipopt_options() -> dict:
    """Tight tolerances (the solution is compared to 1e-6 on the boundary) and no printing."""
    return {
        "tol": 1e-10,
        "constr_viol_tol": 1e-10,
        "acceptable_tol": 1e-8,
        "max_iter": 300,
        "print_level": 0,
        "sb": "yes",
        "honor_original_bounds": "yes",
    }


@dataclass
class TransitionConfig:
    """Limits and discretisation of the transition problem.

    The height band brackets the Go2's standing COM height (`go2_description().stand_com_height`,
    about 0.316 m): 0.15 m is a deep crouch, 0.42 m is legs almost straight.
    """

    degree: int = 3               # polynomial degree K of F(t); the report uses a cubic
    z_min: float = 0.15           # COM height band, m
    z_max: float = 0.42
    t_f_min: float = 0.15         # transition duration bounds, s
    t_f_max: float = 2.0
    n_check: int = 41             # check points in tau (uniform, endpoints included) for the path constraints
    rk4_substeps: int = 2         # RK4 steps per check interval in the single shooting
    n_scan: int = 32              # t_f grid (geometric) for the warm start / the batched scan
    refine_tol: float = 1e-7      # final t_f bracket width of the batched golden-section refinement, s
    ipopt_options: dict = field(default_factory=_default_ipopt_options)

    def __post_init__(self) -> None:
        if int(self.degree) != self.degree or self.degree < 1:
            raise ValueError(f"TransitionConfig.degree must be an integer >= 1, got {self.degree}")
        if not (math.isfinite(self.z_min) and math.isfinite(self.z_max) and self.z_min < self.z_max):
            raise ValueError(f"TransitionConfig needs finite z_min < z_max, got [{self.z_min}, {self.z_max}]")
        if not (0.0 < self.t_f_min < self.t_f_max < math.inf):
            raise ValueError(
                f"TransitionConfig needs 0 < t_f_min < t_f_max < inf, got [{self.t_f_min}, {self.t_f_max}]"
            )
        if self.n_check < 2 or self.rk4_substeps < 1 or self.n_scan < 3 or not self.refine_tol > 0:
            raise ValueError(
                "TransitionConfig needs n_check >= 2, rk4_substeps >= 1, n_scan >= 3 and refine_tol > 0, got "
                f"{self.n_check}, {self.rk4_substeps}, {self.n_scan}, {self.refine_tol}"
            )


# ---------------------------------------------------------------------------------------------------
# Closed-form pieces (numpy, shared with the batched solver)
# ---------------------------------------------------------------------------------------------------


def gram_matrix(degree: int) -> np.ndarray:
    """H with int_0^1 (sum_k d_k tau^k)^2 dtau = d^T H d (the Hilbert matrix), [K+1, K+1]."""
    k = np.arange(degree + 1)
    return 1.0 / (k[:, None] + k[None, :] + 1.0)


def terminal_map(degree: int) -> np.ndarray:
    """A [2, K+1] with rows (velocity, position): the normalised coefficients' effect at tau = 1."""
    k = np.arange(degree + 1, dtype=float)
    return np.stack([1.0 / (k + 1.0), 1.0 / ((k + 1.0) * (k + 2.0))])


def check_taus(n_check: int) -> np.ndarray:
    """The uniform check points in tau, endpoints included."""
    return np.linspace(0.0, 1.0, n_check)


def height_rows(taus: np.ndarray, degree: int) -> np.ndarray:
    """Phi [n, K+1]: p_z(tau) = p0 + v0 t_f tau - g t_f^2 tau^2 / 2 + t_f^2 Phi(tau) d."""
    k = np.arange(degree + 1, dtype=float)
    return taus[:, None] ** (k + 2.0) / ((k + 1.0) * (k + 2.0))


def force_rows(taus: np.ndarray, degree: int) -> np.ndarray:
    """Psi [n, K+1]: F(tau) = Psi(tau) d."""
    return taus[:, None] ** np.arange(degree + 1, dtype=float)


def terminal_rhs(s0: np.ndarray, s_d: np.ndarray, t_f: np.ndarray | float) -> np.ndarray:
    """b [..., 2 axes, 2 rows]: A d_axis = b_axis is the terminal condition for duration t_f.

    From v(t_f) = v0 - g_j t_f + t_f sum d_k/(k+1) and p(t_f) = p0 + v0 t_f - g_j t_f^2/2
    + t_f^2 sum d_k/((k+1)(k+2)), with g_j = (0, g) for the axes (x, z).
    """
    t = np.asarray(t_f, dtype=float)[..., None]
    g = np.array([0.0, GRAVITY])
    p0, v0, pd, vd = s0[..., :2], s0[..., 2:], s_d[..., :2], s_d[..., 2:]
    b_v = (vd - v0) / t + g
    b_p = (pd - p0 - v0 * t) / t**2 + 0.5 * g
    return np.stack([b_v, b_p], axis=-1)


def min_norm_coeffs(s0: np.ndarray, s_d: np.ndarray, t_f: np.ndarray | float, degree: int):
    """Normalised coefficients d [..., K+1, 2] of least cost meeting the boundary states, ignoring the
    path constraints, and that cost: the warm start, and the exact answer when no path bound is active."""
    H, A = gram_matrix(degree), terminal_map(degree)
    Hinv_At = np.linalg.solve(H, A.T)                       # [K+1, 2]
    W = np.linalg.inv(A @ Hinv_At)                          # [2, 2]
    b = terminal_rhs(s0, s_d, t_f)                          # [..., axis, 2]
    lam = b @ W.T                                           # W symmetric
    d = np.einsum("kr,...ar->...ka", Hinv_At, lam)
    cost = np.asarray(t_f, dtype=float) * np.einsum("...ar,rq,...aq->...", b, W, b)
    return d, cost


def normalized_to_raw(d: np.ndarray, t_f: float) -> np.ndarray:
    """F_k = d_k / t_f^k: the coefficients of F in seconds, as the report writes them."""
    return d / t_f ** np.arange(d.shape[-2], dtype=float)[:, None]


def propagate(coeffs: np.ndarray, s0: np.ndarray, t: np.ndarray):
    """Closed-form (p [T,2], v [T,2], a [T,2]) of the point mass under F(t) = sum_k coeffs[k] t^k."""
    t = np.asarray(t, dtype=float).reshape(-1, 1)
    k = np.arange(coeffs.shape[0], dtype=float)
    g = np.array([0.0, GRAVITY])
    tk = t[:, :, None] ** k[None, None, :]                                 # [T, 1, K+1]
    F = np.einsum("tik,ka->ta", tk, coeffs)
    v = s0[2:] - g * t + np.einsum("tik,ka->ta", tk * t[:, :, None] / (k + 1.0), coeffs)
    p = (s0[:2] + s0[2:] * t - 0.5 * g * t**2
         + np.einsum("tik,ka->ta", tk * t[:, :, None] ** 2 / ((k + 1.0) * (k + 2.0)), coeffs))
    return p, v, F - g


# ---------------------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------------------


@dataclass
class TransitionSolution:
    """An optimal transition: F(t) = sum_k coeffs[k] t^k on [0, t_f] takes s0 to s_d."""

    coeffs: np.ndarray   # [K+1, 2] raw coefficients (x, z) of F(t), t in seconds
    t_f: float
    cost: float          # int_0^{t_f} ||F||^2 dt
    s0: np.ndarray       # [4]
    s_d: np.ndarray      # [4]

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p [T,2], v [T,2], a [T,2]) at times t in [0, t_f], a = F - g e_z the COM acceleration.

        Outside [0, t_f] the polynomial means nothing, so such times are refused rather than extrapolated.
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        if t.size and (not np.all(np.isfinite(t)) or t.min() < -1e-9 or t.max() > self.t_f + 1e-9):
            raise ValueError(
                f"sample times must lie in [0, t_f={self.t_f:.6g}] s, got [{t.min()}, {t.max()}]"
            )
        return propagate(self.coeffs, self.s0, np.clip(t, 0.0, self.t_f))


def validate_state(name: str, s: np.ndarray, cfg: TransitionConfig) -> np.ndarray:
    """A float64 copy of a boundary state [p_x, p_z, v_x, v_z], or a ValueError saying what is wrong."""
    arr = np.asarray(s, dtype=float)
    if arr.shape != (STATE_DIM,):
        raise ValueError(f"{name} must have shape (4,) = [p_x, p_z, v_x, v_z], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if not cfg.z_min <= arr[1] <= cfg.z_max:
        raise ValueError(
            f"{name} COM height p_z={arr[1]:.4g} m is outside the band "
            f"[z_min={cfg.z_min}, z_max={cfg.z_max}] m"
        )
    return arr.copy()


def solve_transition(
    s0: np.ndarray, s_d: np.ndarray, cfg: TransitionConfig | None = None
) -> TransitionSolution:
    """Solve eq. (6) by single shooting (RK4 in tau) with Ipopt, warm-started from a t_f scan.

    Raises ValueError when the inputs are malformed, or when Ipopt does not converge / the problem is
    infeasible, naming the constraints that the last iterate violates.
    """
    cfg = cfg or TransitionConfig()
    s0 = validate_state("s0", s0, cfg)
    s_d = validate_state("s_d", s_d, cfg)
    nlp = _nlp(cfg.degree, cfg.n_check, cfg.rk4_substeps, _options_key(cfg.ipopt_options))
    w0 = _warm_start(s0, s_d, cfg)
    n_int = max(cfg.n_check - 2, 0)
    lbg = np.concatenate([np.zeros(STATE_DIM), np.full(n_int, cfg.z_min), np.zeros(cfg.n_check)])
    ubg = np.concatenate([np.zeros(STATE_DIM), np.full(n_int, cfg.z_max), np.full(cfg.n_check, np.inf)])
    nd = 2 * (cfg.degree + 1)
    lbx = np.concatenate([np.full(nd, -np.inf), [cfg.t_f_min]])
    ubx = np.concatenate([np.full(nd, np.inf), [cfg.t_f_max]])
    res = nlp(x0=w0, p=np.concatenate([s0, s_d]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = nlp.stats()
    w = np.asarray(res["x"], dtype=float).reshape(-1)
    problems = _violations(w, s0, s_d, cfg)
    if not stats["success"] or problems or not np.all(np.isfinite(w)):
        raise ValueError(
            f"transition from s0={np.round(s0, 4).tolist()} to s_d={np.round(s_d, 4).tolist()} "
            f"(z in [{cfg.z_min}, {cfg.z_max}] m, F_z >= 0, t_f in [{cfg.t_f_min}, {cfg.t_f_max}] s, "
            f"degree {cfg.degree}) failed: Ipopt returned '{stats['return_status']}'"
            + ("; at its last iterate " + "; ".join(problems) if problems else "")
        )
    d, t_f = _unpack(w, cfg.degree)
    return TransitionSolution(
        coeffs=normalized_to_raw(d, t_f),
        t_f=t_f,
        cost=float(t_f * np.einsum("ka,kl,la->", d, gram_matrix(cfg.degree), d)),
        s0=s0,
        s_d=s_d,
    )


# ---------------------------------------------------------------------------------------------------
# CasADi single shooting
# ---------------------------------------------------------------------------------------------------


def _options_key(options: dict) -> tuple:
    return tuple(sorted((str(k), v) for k, v in options.items()))


def _unpack(w: np.ndarray, degree: int) -> tuple[np.ndarray, float]:
    """Decision vector [d_x (K+1), d_z (K+1), t_f] -> (d [K+1, 2], t_f)."""
    n = degree + 1
    return np.stack([w[:n], w[n:2 * n]], axis=1), float(w[2 * n])


@lru_cache(maxsize=16)
def _nlp(degree: int, n_check: int, rk4_substeps: int, options_key: tuple) -> ca.Function:  # noqa: F821
    import casadi as ca  # only the NLP needs CasADi; simulation and control import this module too

    """The Ipopt solver of eq. (6), built once per structure; s0 and s_d are parameters, the bounds
    (height band, t_f range) are passed at solve time so one solver serves every config value."""
    n = degree + 1
    d_x, d_z, t_f = ca.SX.sym("d_x", n), ca.SX.sym("d_z", n), ca.SX.sym("t_f")
    par = ca.SX.sym("par", 2 * STATE_DIM)
    s0, s_d = par[:STATE_DIM], par[STATE_DIM:]

    def force(tau: float) -> tuple[ca.SX, ca.SX]:
        basis = [tau**k for k in range(n)]  # tau is a number at every RK4 stage: F is linear in d
        return ca.dot(ca.DM(basis), d_x), ca.dot(ca.DM(basis), d_z)

    def rhs(tau: float, s: ca.SX) -> ca.SX:
        f_x, f_z = force(tau)
        return t_f * ca.vertcat(s[2], s[3], f_x, f_z - GRAVITY)

    h = 1.0 / ((n_check - 1) * rk4_substeps)
    s, tau = s0, 0.0
    heights, forces = [], [force(0.0)[1]]
    for i in range(1, n_check):
        for _ in range(rk4_substeps):
            k1 = rhs(tau, s)
            k2 = rhs(tau + h / 2, s + h / 2 * k1)
            k3 = rhs(tau + h / 2, s + h / 2 * k2)
            k4 = rhs(tau + h, s + h * k3)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tau += h
        tau = i / (n_check - 1)  # no drift of the stage times
        if i < n_check - 1:      # the endpoint heights are fixed by s0 and s_d, validated in the band
            heights.append(s[1])
        forces.append(force(tau)[1])
    H = ca.DM(gram_matrix(degree))
    cost = t_f * (ca.bilin(H, d_x, d_x) + ca.bilin(H, d_z, d_z))  # exact quadrature of int ||F||^2
    g = ca.vertcat(s - s_d, *heights, *forces)
    nlp = {"x": ca.vertcat(d_x, d_z, t_f), "p": par, "f": cost, "g": g}
    opts = {"ipopt": dict(options_key), "print_time": False, "verbose": False}
    return ca.nlpsol("transition", "ipopt", nlp, opts)


def _path_values(d: np.ndarray, t_f: float, s0: np.ndarray, cfg: TransitionConfig):
    """(taus, p_z at the check points, F_z at the check points) in closed form."""
    taus = check_taus(cfg.n_check)
    z = (s0[1] + s0[3] * t_f * taus - 0.5 * GRAVITY * (t_f * taus) ** 2
         + t_f**2 * height_rows(taus, cfg.degree) @ d[:, 1])
    return taus, z, force_rows(taus, cfg.degree) @ d[:, 1]


def _scan(s0: np.ndarray, s_d: np.ndarray, cfg: TransitionConfig):
    """(t_f grid, min-norm d per t_f, their cost, their worst path violation) on the geometric grid."""
    grid = np.geomspace(cfg.t_f_min, cfg.t_f_max, cfg.n_scan)
    d, cost = min_norm_coeffs(s0, s_d, grid, cfg.degree)          # [G, K+1, 2], [G]
    viol = np.array([_worst_violation(d[i], grid[i], s0, cfg) for i in range(grid.size)])
    return grid, d, cost, viol


def _worst_violation(d: np.ndarray, t_f: float, s0: np.ndarray, cfg: TransitionConfig) -> float:
    _, z, f_z = _path_values(d, t_f, s0, cfg)
    return float(max(np.max(cfg.z_min - z), np.max(z - cfg.z_max), np.max(-f_z) * t_f**2, 0.0))


def _warm_start(s0: np.ndarray, s_d: np.ndarray, cfg: TransitionConfig) -> np.ndarray:
    """Best min-norm point of a coarse t_f scan: the cheapest one that meets the path constraints, or
    the least violating one when none does (Ipopt then only has to bend the force profile)."""
    grid, d, cost, viol = _scan(s0, s_d, cfg)
    ok = viol <= 0.0
    i = int(np.argmin(np.where(ok, cost, np.inf))) if ok.any() else int(np.argmin(viol))
    return np.concatenate([d[i, :, 0], d[i, :, 1], [grid[i]]])


def _violations(w: np.ndarray, s0: np.ndarray, s_d: np.ndarray, cfg: TransitionConfig) -> list[str]:
    """What a decision vector gets wrong, checked independently of CasADi by the closed form."""
    if not np.all(np.isfinite(w)):
        return ["the iterate is not finite"]
    d, t_f = _unpack(w, cfg.degree)
    out = []
    p, v, _ = propagate(normalized_to_raw(d, t_f), s0, np.array([t_f]))
    err = np.abs(np.concatenate([p[0], v[0]]) - s_d)
    if err.max() > _TERMINAL_TOL:
        names = ("p_x", "p_z", "v_x", "v_z")
        out.append(f"s(t_f) = s_d missed by {err.max():.3g} (in {names[int(err.argmax())]})")
    taus, z, f_z = _path_values(d, t_f, s0, cfg)
    for label, gap in (
        (f"z >= z_min={cfg.z_min}", cfg.z_min - z),
        (f"z <= z_max={cfg.z_max}", z - cfg.z_max),
        ("F_z >= 0", -f_z),
    ):
        if gap.max() > _PATH_TOL:
            out.append(f"{label} violated by {gap.max():.3g} at tau={taus[int(gap.argmax())]:.3f}")
    for label, bound in (("t_f_min", cfg.t_f_min), ("t_f_max", cfg.t_f_max)):
        if abs(t_f - bound) <= 1e-9 and out:
            out.append(f"t_f pinned at {label}={bound}")
    return out
