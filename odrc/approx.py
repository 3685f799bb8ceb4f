"""Successive approximation of the ODRC law over a finite horizon, eqs (25)-(27), and index (16).

On the grid t_n = t0 + n dt, n = 0..M, iteration k = 1, 2, ... computes, from x^(k-1) and
g^(k-1) (both zero for k = 0):

    g'^(k) = (P S - A^T) g^(k) - P f(x^(k-1)) - f_x^T(x^(k-1)) [P x^(k-1) + P_bar w + g^(k-1)],
             g^(k)(tf) = 0, solved backward in time                                  (25)
    x'^(k) = (A - S P) x^(k) + (D H - S P_bar) w - S g^(k) + f(x^(k-1)),  x^(k)(t0) = x0  (26)

Both are linear with known inputs, so each is propagated *exactly* for inputs held constant
over a step: x_{n+1} = Phi x_n + Gamma u_n with Phi = e^{A_cl dt}, Gamma = int_0^dt e^{A_cl s} ds
(zero-order hold by the matrix exponential).  The value held over [t_n, t_{n+1}] is the mean
of the input's two end samples, which makes the scheme second-order in dt.  The recursion is
one banded triangular solve (:func:`affine_recursion`, BLAS ``dtbsv``), so no Python loop
runs over time steps.

The horizon's end condition g(tf) = 0 stands for the paper's g(inf) = 0: it makes
lambda(tf) = P x(tf) + P_bar w(tf), i.e. the finite-horizon problem with the infinite-horizon
linear cost-to-go as terminal cost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.linalg.blas import dtbsv

from .design import OdrcDesign
from .errors import ConfigError

#: Above this state norm a trajectory is declared divergent.
DIVERGENCE_NORM = 1e3

#: numpy's trapezoid rule (``trapz`` before numpy 2.0); scipy.integrate is imported only by
#: :func:`closed_loop`, which needs solve_ivp.
_trapezoid = getattr(np, "trapezoid", None) or np.trapz


def zoh_matrices(A: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^{A dt} and Gamma = int_0^dt e^{A s} ds, from one exponential of [[A, I], [0, 0]] dt."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = A
    M[:n, n:] = np.eye(n)
    E = scipy.linalg.expm(M * dt)
    return E[:n, :n], E[:n, n:]


def affine_recursion(M: np.ndarray, s: np.ndarray, z0: np.ndarray | None = None) -> np.ndarray:
    """Solve z_{n+1} = M_n z_n + s_n, n = 0..N-1, for z_1..z_N; returns shape (N, d).

    The recursion is the block lower-bidiagonal system [I; -M_1 I; ...] z = s (+ M_0 z0 in the
    first block), solved by one banded triangular solve (BLAS ``dtbsv``, bandwidth 2d - 1):
    no Python loop over n.  ``M`` may be a broadcast view (a constant M_n).

    Parameters
    ----------
    M : (N, d, d)
    s : (N, d)
    z0 : (d,), optional
        Initial value (zero if omitted).
    """
    N, d, _ = M.shape
    b = np.array(s, dtype=float).reshape(N, d)
    if z0 is not None:
        b[0] += M[0] @ np.asarray(z0, float)
    # LAPACK lower band storage ab[k, c] = A[c + k, c], column c = d n' + j: built directly in
    # Fortran order (A2[n', j, k] = ab[k, d n' + j]).  Column (n - 1, j) holds -M_n[i, j] at
    # k = d + i - j (row d n + i), n = 1..N-1.
    A2 = np.zeros((N, d, 2 * d))
    A2[:, :, 0] = 1.0
    for j in range(d):
        A2[:N - 1, j, d - j:2 * d - j] = -M[1:, :, j]
    z = dtbsv(2 * d - 1, A2.reshape(N * d, 2 * d).T, b.reshape(-1), lower=1, diag=1)
    return z.reshape(N, d)


def propagate_held(Phi: np.ndarray, Gamma: np.ndarray, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """z_{n+1} = Phi z_n + Gamma u_n for n = 0..M-1, vectorised; returns z of shape (M+1, n).

    One call of :func:`affine_recursion` with M_n = Phi (the plain recursion, in BLAS).
    """
    u = np.asarray(u, dtype=float)
    z0 = np.asarray(z0, dtype=float)
    M = u.shape[0]
    z = np.empty((M + 1, Phi.shape[0]))
    z[0] = z0
    z[1:] = affine_recursion(np.broadcast_to(Phi, (M,) + Phi.shape), u @ Gamma.T, z0)
    return z


def exosystem_trajectory(F: np.ndarray, w0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """w(t) = e^{F t} w0 for the oscillator exosystem F = [[0, I], [-Omega, 0]], shape (len(t), 2N)."""
    n = F.shape[0] // 2
    om = np.sqrt(np.maximum(-np.diag(F[n:, :n]), 0.0))
    v0, dv0 = np.asarray(w0[:n], float), np.asarray(w0[n:], float)
    wt = np.multiply.outer(t, om)
    c, s = np.cos(wt), np.sin(wt)
    safe = np.where(om > 0, om, 1.0)
    sin_over = np.where(om > 0, s / safe, np.asarray(t)[:, None])
    v = v0 * c + dv0 * sin_over
    dv = -v0 * om * s + dv0 * c
    return np.concatenate([v, dv], axis=1)


def average_index(t: np.ndarray, x: np.ndarray, u: np.ndarray, Q: np.ndarray, R: np.ndarray) -> float:
    """J = 1/(tf - t0) int (x^T Q x + u^T R u) dt, eq. (16) on a finite horizon (trapezoid)."""
    integrand = np.einsum("ni,ij,nj->n", x, Q, x) + float(R[0, 0]) * np.asarray(u).reshape(-1) ** 2
    return float(_trapezoid(integrand, t) / (t[-1] - t[0]))


@dataclass
class ApproxResult:
    """Outcome of :func:`successive_approximation`.

    Attributes
    ----------
    t : (M+1,) time grid (s)
    w : (M+1, 2N) exosystem state
    x : list of (M+1, 4) arrays, x^(k) for k = 1..N
    g : list of (M+1, 4) arrays, g^(k) for k = 1..N
    J_approx : list of J evaluated on (x^(k), u^(k)), the approximation's own trajectory
    sup_dg : list of sup_t |g^(k) - g^(k-1)| (max norm), k = 1..N
    diverged_at : first k whose x^(k) left the region |x| < DIVERGENCE_NORM, or None
    wall_s : wall time of the iterations (s), design excluded
    """

    t: np.ndarray
    w: np.ndarray
    x: list = field(default_factory=list)
    g: list = field(default_factory=list)
    J_approx: list = field(default_factory=list)
    sup_dg: list = field(default_factory=list)
    diverged_at: int | None = None
    wall_s: float = 0.0


def _held(v: np.ndarray) -> np.ndarray:
    """Mean of each interval's end samples: the value held over [t_n, t_{n+1}]."""
    return 0.5 * (v[1:] + v[:-1])


def horizon_grid(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float,
                 dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checked initial states and the grid t_n = n h on [0, horizon_s] of the iterations.

    Returns ``(x0, w0, t)`` as float arrays; raises a one-line :class:`ConfigError` unless
    dt_s > 0, horizon_s >= 10 dt_s, x0 has shape (4,) and w0 the exosystem's (2N,).
    """
    if not (dt_s > 0 and horizon_s >= 10 * dt_s):
        raise ConfigError(f"horizon_s = {horizon_s!r}, dt_s = {dt_s!r}: expected dt_s > 0 and horizon_s >= 10 dt_s")
    x0 = np.asarray(x0, float)
    w0 = np.asarray(w0, float)
    if x0.shape != (4,) or w0.shape != (design.F.shape[0],):
        raise ConfigError(f"x0, w0: expected shapes (4,) and ({design.F.shape[0]},), got {x0.shape} and {w0.shape}")
    return x0, w0, np.linspace(0.0, horizon_s, int(round(horizon_s / dt_s)) + 1)


def successive_approximation(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float,
                             dt_s: float, iterations: int) -> ApproxResult:
    """Run ``iterations`` steps of (25)-(26) on [0, horizon_s] with step ``dt_s``.

    Parameters
    ----------
    design : OdrcDesign
    x0 : (4,) initial state [v, r, psi_e, psi_I]
    w0 : (2N,) initial exosystem state
    horizon_s, dt_s : float
        Horizon tf - t0 and grid step (s).
    iterations : int
        N >= 1.
    """
    if iterations < 1:
        raise ConfigError(f"iterations = {iterations!r}: expected an integer >= 1")
    x0, w0, t = horizon_grid(design, x0, w0, horizon_s, dt_s)
    dt = t[1] - t[0]
    w = exosystem_trajectory(design.F, w0, t)
    res = ApproxResult(t=t, w=w)
    start = time.perf_counter()

    model, P, Pbar, S = design.model, design.P, design.Pbar, design.S
    Acl = model.A - S @ P
    Phi_f, Gam_f = zoh_matrices(Acl, dt)       # forward, (26)
    Phi_b, Gam_b = zoh_matrices(Acl.T, dt)     # backward in s = tf - t, (25)
    exo_in = w @ (design.E - S @ Pbar).T  # (E - S P_bar) w, E = D H
    Pbar_w = w @ Pbar.T
    BtR = np.linalg.solve(design.R, model.B.reshape(1, -1))  # R^-1 B^T

    x_prev = np.zeros((t.size, 4))
    g_prev = np.zeros((t.size, 4))
    for k in range(1, iterations + 1):
        costate = x_prev @ P.T + Pbar_w + g_prev                    # P x + P_bar w + g
        f_prev = model.f(x_prev)
        h = -(f_prev @ P.T) - model.f_x_transpose_times(x_prev, costate)
        # dg/ds = A_cl^T g - h, g(s=0) = 0, s = tf - t: run on the reversed grid.
        g_rev = propagate_held(Phi_b, Gam_b, np.zeros(4), -_held(h[::-1]))
        g = g_rev[::-1]
        u_in = exo_in - g @ S.T + f_prev
        x = propagate_held(Phi_f, Gam_f, x0, _held(u_in))
        res.sup_dg.append(float(np.max(np.abs(g - g_prev))))
        res.g.append(g)
        res.x.append(x)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > DIVERGENCE_NORM:
            res.diverged_at = k
            res.J_approx.append(float("inf"))
            break
        u = -(x @ P.T + Pbar_w + g) @ BtR.T
        res.J_approx.append(average_index(t, x, u, design.Q, design.R))
        x_prev, g_prev = x, g
    res.wall_s = time.perf_counter() - start
    return res


@dataclass(frozen=True)
class ClosedLoop:
    """The nonlinear plant (7) under the Nth-order law (27), integrated by solve_ivp."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    J: float
    diverged: bool


def closed_loop(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, t: np.ndarray,
                g: np.ndarray | None = None, *, rtol: float = 1e-8, atol: float = 1e-10) -> ClosedLoop:
    """Apply u_N = -R^-1 B^T [P x + P_bar w + g^(N)(t)] to x' = A x + B u + E w + f(x), E = D H.

    ``g`` is given on the grid ``t`` and interpolated linearly; ``None`` means g = 0 (the k = 1
    law: LQR with wave feed-forward).  Stops early, with ``diverged=True`` and J = inf, when
    |x| exceeds :data:`DIVERGENCE_NORM`.

    This is the independent reference (a Python right-hand side, seconds per law);
    :func:`odrc.compensation.closed_loop_discrete` computes the same law's J in tens of
    milliseconds and is what ``odrc approx`` uses.
    """
    model = design.model
    BtR = np.linalg.solve(design.R, model.B.reshape(1, -1))[0]
    K, Kw = design.K[0], design.Kw[0]
    gB = np.zeros(t.size) if g is None else g @ BtR   # R^-1 B^T g on the grid
    w0 = np.asarray(w0, float)
    n = design.F.shape[0] // 2
    om = np.sqrt(np.maximum(-np.diag(design.F[n:, :n]), 0.0))
    # w(t) = [a cos(om t) + b sin(om t), om (b cos - a sin)]: only d = H w and Kw w are needed,
    # so fold both into sums of cos and sin with precomputed weights (no per-call matrices).
    a, b = w0[:n], np.where(om > 0, w0[n:] / np.where(om > 0, om, 1.0), 0.0)
    k_cos = Kw[:n] * a + Kw[n:] * om * b
    k_sin = Kw[:n] * b - Kw[n:] * om * a
    if design.D is None:     # the paper's scalar d = H w through D
        Hv, Dv = design.H[0, :n], model.D
        d_cos, d_sin = Hv * a, Hv * b

        def exo(c, s):
            return Dv * (d_cos @ c + d_sin @ s)
    else:                    # E w = E1 (a c + b s) + E2 om (b c - a s), E = [E1, E2] = D H
        E1, E2 = design.E[:, :n], design.E[:, n:]
        e_cos, e_sin = (E1 * a + E2 * (om * b)).T, (E1 * b - E2 * (om * a)).T    # (n, 4)

        def exo(c, s):
            return c @ e_cos + s @ e_sin
    Acl = model.A - np.outer(model.B, K)
    Bv, G, reading = model.B, model.G, model.reading

    def rhs(tt, x):
        c, s = np.cos(om * tt), np.sin(om * tt)
        u_ff = -(k_cos @ c + k_sin @ s) - np.interp(tt, t, gB)
        xd = Acl @ x + Bv * u_ff + exo(c, s)
        v, r = x[0], x[1]
        if reading == "signed":
            phi = (v * abs(v), r * abs(r), v * abs(r), abs(v) * r)
        else:
            phi = (v * v, r * r, v * r, v * r)
        xd[:2] += G @ phi
        return xd

    import scipy.integrate  # here only: its import alone costs more than the iterations

    def blowup(tt, x):
        return DIVERGENCE_NORM - np.max(np.abs(x))
    blowup.terminal = True

    sol = scipy.integrate.solve_ivp(rhs, (t[0], t[-1]), np.asarray(x0, float), t_eval=t,
                                    rtol=rtol, atol=atol, events=blowup, method="DOP853")
    if sol.status == 1 or sol.t.size < t.size:
        return ClosedLoop(sol.t, sol.y.T, np.array([]), float("inf"), True)
    x = sol.y.T
    w = exosystem_trajectory(design.F, w0, t)
    u = -(x @ K + w @ Kw + gB)
    return ClosedLoop(t, x, u, average_index(t, x, u, design.Q, design.R), False)
