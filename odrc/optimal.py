"""Independent optimality check of the ODRC law: the finite-horizon optimal control problem (18).

Two solvers of the *same* problem, both independent of the successive approximation
(25)-(26) of :mod:`odrc.approx` (which only supplies an initial guess):

* :func:`solve_tpbv` -- the two-point boundary-value problem (18) by collocation
  (:func:`scipy.integrate.solve_bvp`, analytic Jacobian);
* :func:`solve_direct` -- direct optimisation of a piecewise-constant rudder on a coarse grid
  (:func:`scipy.optimize.minimize`, L-BFGS-B with the exact discrete gradient of an RK4
  transcription).

The law's own solvers, :func:`odrc.compensation.solve_compensation` (Newton's method and the
relaxed successive approximation on the cost C below), are checked against these two.

The problem
-----------
Plant (7) with the wave exosystem (13)-(15), on [0, tf]:

    x' = A x + B u + f(x) + D H w(t),   w' = F w,   x(0) = x0, w(0) = w0.

Cost (a Bolza problem: the paper's integrand plus a terminal cost)

    C(u) = int_0^tf (x^T Q x + u^T R u) dt + x(tf)^T P x(tf) + 2 x(tf)^T P_bar w(tf).     (*)

Derivation of the factor conventions.  With the *usual* costate p the Hamiltonian of (*) is
Ham = x^T Q x + u^T R u + p^T (A x + B u + f(x) + D H w), so

    dHam/du = 0       ->  u = -1/2 R^-1 B^T p,
    -p' = dHam/dx     ->  -p' = 2 Q x + A^T p + f_x^T(x) p,
    p(tf) = d/dx [x^T P x + 2 x^T P_bar w](tf) = 2 P x(tf) + 2 P_bar w(tf).

The paper writes u* = -R^-1 B^T lambda (18), so its lambda is **half the usual costate**,
lambda = p / 2 (equivalently: lambda is the usual costate of the cost 1/2 C).  Dividing the
three lines by 2 gives exactly (18) with the terminal condition

    -lambda' = Q x + A^T lambda + f_x^T(x) lambda,   x' = A x - S lambda + f(x) + D H w,
    x(0) = x0,   lambda(tf) = P x(tf) + P_bar w(tf),      S = B R^-1 B^T.

This terminal condition is what approx.py's g(tf) = 0 means (g = lambda - P x - P_bar w),
and a fixed point of (25)-(26) satisfies (18): substituting lambda = P x + P_bar w + g into
(18) and using (20) and (21) gives g' = (P S - A^T) g - P f(x) - f_x^T(x) lambda, which is
(25) at x^(k-1) = x^(k).  The terminal cost is the infinite-horizon cost-to-go of the linear
problem up to a term that depends on w(tf) alone (which no control can change, so it is
dropped).  Hence (18) with this terminal condition is the stationarity condition of (*),
C is what both solvers minimise, and ``cost`` (C) is the quantity a true optimum must not
exceed.  The paper's index (16), J = C_run / tf without the terminal cost
(:func:`odrc.approx.average_index`), is reported as ``J`` for comparison with Table 3;
J alone is *not* guaranteed to be smallest at the optimum of (*) (the terminal term trades
against it), only C is.

Everything here is pure numpy/scipy; nothing imports mujoco.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.optimize

from .approx import average_index, exosystem_trajectory, successive_approximation
from .compensation import basis_hessian, costate_hessian  # noqa: F401 (re-exported)
from .design import OdrcDesign
from .errors import ConfigError


@dataclass(frozen=True)
class OptimalSolution:
    """An optimal (or stationary) trajectory of problem (*) on [0, tf].

    Attributes
    ----------
    t : (M,) grid (s) the trajectory is reported on
    x : (M, 4) state
    u : (M,) rudder (rad)
    w : (M, 2N) exosystem state
    lam : (M, 4) or None
        Costate lambda of (18) (half the usual costate); None for :func:`solve_direct`.
    J : float
        Paper's average index (16) on [0, tf], :func:`odrc.approx.average_index`.
    cost : float
        Bolza cost C of (*), running integral plus terminal cost.
    converged : bool
    max_residual : float
        solve_bvp: largest relative collocation residual; direct: gradient inf-norm.
    boundary_residual : float
        solve_bvp: largest boundary-condition residual (0 for direct).
    message : str
    n_nodes : int
        solve_bvp mesh size, or number of control segments for the direct method.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    w: np.ndarray
    lam: np.ndarray | None
    J: float
    cost: float
    converged: bool
    max_residual: float
    boundary_residual: float
    message: str
    n_nodes: int


# ----------------------------------------------------------------------------- costs

def terminal_cost(design: OdrcDesign, x_tf: np.ndarray, w_tf: np.ndarray) -> float:
    """x^T P x + 2 x^T P_bar w at tf, the terminal cost of (*)."""
    x_tf = np.asarray(x_tf, float)
    return float(x_tf @ design.P @ x_tf + 2.0 * x_tf @ design.Pbar @ np.asarray(w_tf, float))


def bolza_cost(design: OdrcDesign, t: np.ndarray, x: np.ndarray, u: np.ndarray, w: np.ndarray) -> float:
    """C of (*): trapezoid integral of x^T Q x + u^T R u over ``t`` plus :func:`terminal_cost`."""
    run = average_index(t, x, u, design.Q, design.R) * (t[-1] - t[0])
    return run + terminal_cost(design, x[-1], w[-1])


# ----------------------------------------------------------------------------- smoothed f for collocation
# (the exact Hessian of lambda^T f, costate_hessian, lives in odrc.compensation)

def _smooth_basis(v, r, eps):
    """phi of the signed reading with |.| replaced by s(.) = sqrt(.^2 + eps^2): value, d, d^2."""
    v = np.asarray(v, float)
    r = np.asarray(r, float)
    sv, sr = np.sqrt(v * v + eps * eps), np.sqrt(r * r + eps * eps)
    phi = np.stack([v * sv, r * sr, v * sr, sv * r], axis=-1)
    z = np.zeros(v.shape)
    d1 = np.stack([np.stack(row, axis=-1) for row in (
        (sv + v * v / sv, z), (z, sr + r * r / sr), (sr, v * r / sr), (v * r / sv, sv))], axis=-2)
    d2 = np.zeros(v.shape + (4, 2, 2))
    d2[..., 0, 0, 0] = 3 * v / sv - v**3 / sv**3
    d2[..., 1, 1, 1] = 3 * r / sr - r**3 / sr**3
    d2[..., 2, 0, 1] = d2[..., 2, 1, 0] = r / sr
    d2[..., 2, 1, 1] = v * eps * eps / sr**3
    d2[..., 3, 0, 1] = d2[..., 3, 1, 0] = v / sv
    d2[..., 3, 0, 0] = r * eps * eps / sv**3
    return phi, d1, d2


class _Nonlinearity:
    """f, f_x and the Hessian of lambda^T f for the BVP, optionally with a smoothed modulus.

    ``smoothing_eps = 0`` uses the model exactly (:meth:`SwayYawModel.f`, ``f_x``); > 0 (signed
    reading only) replaces |.| by sqrt(.^2 + eps^2), a C-infinity f within G eps^2 of the exact
    one, because collocation needs a smooth right-hand side (the exact signed f_x has kinks
    and its Hessian jumps where v or r changes sign).
    """

    def __init__(self, design: OdrcDesign, smoothing_eps: float = 0.0):
        self.model = design.model
        self.G = design.model.G
        self.eps = float(smoothing_eps) if design.model.reading == "signed" else 0.0

    def f(self, x):
        if self.eps == 0.0:
            return self.model.f(x)
        phi, _, _ = _smooth_basis(x[..., 0], x[..., 1], self.eps)
        out = np.zeros(x.shape)
        out[..., :2] = phi @ self.G.T
        return out

    def f_x(self, x):
        if self.eps == 0.0:
            return self.model.f_x(x)
        _, d1, _ = _smooth_basis(x[..., 0], x[..., 1], self.eps)
        out = np.zeros(x.shape[:-1] + (4, 4))
        out[..., :2, :2] = np.einsum("ik,...kj->...ij", self.G, d1)
        return out

    def hessian(self, x, lam):
        c = lam[..., :2] @ self.G
        if self.eps == 0.0:
            Hb = basis_hessian(x[..., 0], x[..., 1], self.model.reading)
        else:
            Hb = _smooth_basis(x[..., 0], x[..., 1], self.eps)[2]
        out = np.zeros(x.shape[:-1] + (4, 4))
        out[..., :2, :2] = np.einsum("...j,...jab->...ab", c, Hb)
        return out


# ----------------------------------------------------------------------------- TPBV (18)

def _check_inputs(design: OdrcDesign, x0, w0, horizon_s):
    x0 = np.asarray(x0, float)
    w0 = np.asarray(w0, float)
    if x0.shape != (4,) or w0.shape != (design.F.shape[0],):
        raise ConfigError(f"x0, w0: expected shapes (4,) and ({design.F.shape[0]},), got {x0.shape} and {w0.shape}")
    if not horizon_s > 0:
        raise ConfigError(f"horizon_s = {horizon_s!r}: expected a number > 0")
    return x0, w0


def initial_guess(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float,
                  dt_s: float = 0.01, stride: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) from the k = 1 trajectory of successive_approximation: y = [x; P x + P_bar w + g]."""
    res = successive_approximation(design, x0, w0, horizon_s, dt_s, 1)
    sl = slice(None, None, stride)
    x, g, w = res.x[0][sl], res.g[0][sl], res.w[sl]
    t = res.t[sl]
    if t[-1] != res.t[-1]:
        t = np.append(t, res.t[-1])
        x = np.vstack([x, res.x[0][-1]])
        g = np.vstack([g, res.g[0][-1]])
        w = np.vstack([w, res.w[-1]])
    lam = x @ design.P.T + w @ design.Pbar.T + g
    return t, np.vstack([x.T, lam.T])


def solve_tpbv(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float, *,
               tol: float = 1e-6, max_nodes: int = 200_000, guess: tuple[np.ndarray, np.ndarray] | None = None,
               report_dt_s: float = 0.01, guess_dt_s: float = 0.01, guess_stride: int = 10,
               smoothing_eps: float = 0.0, analytic_jacobian: bool = True) -> OptimalSolution:
    """Solve the TPBV problem (18) on [0, horizon_s] with lambda(tf) = P x(tf) + P_bar w(tf).

    y = [x; lambda] in R^8, fun and an analytic fun_jac for :func:`scipy.integrate.solve_bvp`.
    The initial guess (unless ``guess = (t, y)`` is given) is the k = 1 trajectory of
    :func:`odrc.approx.successive_approximation` (step ``guess_dt_s``, every
    ``guess_stride``-th node).  The result is reported on a uniform grid of ``report_dt_s``
    (the solver's C^1 cubic interpolant), on which J and C are evaluated by the trapezoid
    rule, exactly like :func:`odrc.approx.average_index` does for the other trajectories.
    """
    x0, w0 = _check_inputs(design, x0, w0, horizon_s)
    model = design.model
    A, Q, S, P, Pbar, F = model.A, design.Q, design.S, design.P, design.Pbar, design.F
    DH = design.E                                  # E = D H, (7) with (15)
    BtR = np.linalg.solve(design.R, model.B.reshape(1, -1))[0]    # R^-1 B^T
    w_tf = exosystem_trajectory(F, w0, np.array([horizon_s]))[0]

    nl = _Nonlinearity(design, smoothing_eps)

    def fun(t, y):
        x, lam = y[:4].T, y[4:].T
        w = exosystem_trajectory(F, w0, t)
        fx = nl.f_x(x)                                        # (m, 4, 4)
        xd = x @ A.T - lam @ S.T + nl.f(x) + w @ DH.T
        ld = -(x @ Q.T + lam @ A + np.einsum("mji,mj->mi", fx, lam))
        return np.vstack([xd.T, ld.T])

    def fun_jac(t, y):
        x, lam = y[:4].T, y[4:].T
        m = x.shape[0]
        fx = nl.f_x(x)
        Hl = nl.hessian(x, lam)
        J = np.zeros((m, 8, 8))
        J[:, :4, :4] = A + fx
        J[:, :4, 4:] = -S
        J[:, 4:, :4] = -Q - Hl
        J[:, 4:, 4:] = -A.T - np.swapaxes(fx, 1, 2)
        return np.moveaxis(J, 0, -1)

    def bc(ya, yb):
        return np.concatenate([ya[:4] - x0, yb[4:] - P @ yb[:4] - Pbar @ w_tf])

    Ja = np.zeros((8, 8))
    Ja[:4, :4] = np.eye(4)
    Jb = np.zeros((8, 8))
    Jb[4:, :4] = -P
    Jb[4:, 4:] = np.eye(4)

    def bc_jac(ya, yb):
        return Ja, Jb

    t_guess, y_guess = guess if guess is not None else initial_guess(
        design, x0, w0, horizon_s, guess_dt_s, guess_stride)
    with np.errstate(all="ignore"):
        sol = scipy.integrate.solve_bvp(fun, bc, t_guess, y_guess,
                                        fun_jac=fun_jac if analytic_jacobian else None, bc_jac=bc_jac,
                                        tol=tol, max_nodes=max_nodes)
    t = np.linspace(0.0, horizon_s, int(round(horizon_s / report_dt_s)) + 1)
    y = sol.sol(t)
    x, lam = y[:4].T, y[4:].T
    w = exosystem_trajectory(F, w0, t)
    u = -(lam @ BtR)
    bres = float(np.max(np.abs(bc(sol.y[:, 0], sol.y[:, -1]))))
    finite = bool(np.all(np.isfinite(y)))
    J = average_index(t, x, u, Q, design.R) if finite else float("inf")
    C = bolza_cost(design, t, x, u, w) if finite else float("inf")
    rms = float(np.max(sol.rms_residuals)) if sol.rms_residuals is not None and sol.rms_residuals.size else float("inf")
    return OptimalSolution(t, x, u, w, lam, J, C, bool(sol.success) and finite, rms, bres,
                           str(sol.message), int(sol.x.size))


# ----------------------------------------------------------------------------- direct method

def _rk4_setup(design: OdrcDesign, w0, horizon_s, n_segments, substeps):
    h = horizon_s / (n_segments * substeps)
    n = n_segments * substeps
    t_nodes = np.linspace(0.0, horizon_s, n + 1)
    t_half = t_nodes[:-1] + 0.5 * h
    DHv = design.E                                     # E = D H
    d_nodes = exosystem_trajectory(design.F, w0, t_nodes) @ DHv.T     # (n+1, 4)
    d_half = exosystem_trajectory(design.F, w0, t_half) @ DHv.T        # (n, 4)
    return h, n, t_nodes, d_nodes, d_half


def _direct_cost(design: OdrcDesign, x0, useg, setup, substeps, want_grad=True):
    """Bolza cost C of (*) for a piecewise-constant u, RK4 transcription, and its exact gradient."""
    h, n, t_nodes, d_nodes, d_half, wN = setup
    model = design.model
    A, Bv, Q, P, Pbar = model.A, model.B, design.Q, design.P, design.Pbar
    R = float(design.R[0, 0])
    G = model.G
    signed = model.reading == "signed"

    def rhs(x, bu, dd):
        v, r = x[0], x[1]
        if signed:
            av, ar = abs(v), abs(r)
            p = (v * av, r * ar, v * ar, av * r)
        else:
            p = (v * v, r * r, v * r, v * r)
        out = A @ x + bu + dd
        out[0] += G[0, 0] * p[0] + G[0, 1] * p[1] + G[0, 2] * p[2] + G[0, 3] * p[3]
        out[1] += G[1, 0] * p[0] + G[1, 1] * p[1] + G[1, 2] * p[2] + G[1, 3] * p[3]
        return out

    def jac_T(x):
        """(A + f_x(x))^T."""
        v, r = x[0], x[1]
        if signed:
            av, ar, sv, sr = abs(v), abs(r), np.sign(v), np.sign(r)
            dphi = ((2 * av, 0.0), (0.0, 2 * ar), (ar, v * sr), (sv * r, av))
        else:
            dphi = ((2 * v, 0.0), (0.0, 2 * r), (r, v), (r, v))
        J = A.copy()
        for i in range(2):
            for j in range(2):
                J[i, j] += sum(G[i, k] * dphi[k][j] for k in range(4))
        return J.T

    xs = np.empty((n + 1, 4))
    xs[0] = x0
    stash = [] if want_grad else None
    for i in range(n):
        ui = useg[i // substeps]
        x = xs[i]
        bu = Bv * ui
        k1 = rhs(x, bu, d_nodes[i])
        z2 = x + 0.5 * h * k1
        k2 = rhs(z2, bu, d_half[i])
        z3 = x + 0.5 * h * k2
        k3 = rhs(z3, bu, d_half[i])
        z4 = x + h * k3
        k4 = rhs(z4, bu, d_nodes[i + 1])
        xs[i + 1] = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        if want_grad:
            stash.append((x, z2, z3, z4))
        if not np.all(np.isfinite(xs[i + 1])) or np.max(np.abs(xs[i + 1])) > 1e6:
            return float("inf"), None, xs
    wts = np.full(n + 1, h)
    wts[0] = wts[-1] = 0.5 * h
    seg_T = h * substeps
    xN = xs[-1]
    C = float(np.einsum("n,ni,ij,nj->", wts, xs, Q, xs) + R * seg_T * np.sum(useg**2)
              + xN @ P @ xN + 2.0 * xN @ Pbar @ wN)
    if not want_grad:
        return C, None, xs
    gu = 2.0 * R * seg_T * np.asarray(useg, float)
    a = 2.0 * P @ xN + 2.0 * Pbar @ wN + 2.0 * wts[-1] * Q @ xN
    for i in range(n - 1, -1, -1):
        x, z2, z3, z4 = stash[i]
        ak1, ak2, ak3, ak4 = h / 6.0 * a, h / 3.0 * a, h / 3.0 * a, h / 6.0 * a
        az4 = jac_T(z4) @ ak4
        ak3 = ak3 + h * az4
        az3 = jac_T(z3) @ ak3
        ak2 = ak2 + 0.5 * h * az3
        az2 = jac_T(z2) @ ak2
        ak1 = ak1 + 0.5 * h * az2
        az1 = jac_T(x) @ ak1
        gu[i // substeps] += Bv @ (ak1 + ak2 + ak3 + ak4)
        a = a + az1 + az2 + az3 + az4
        if i > 0:
            a = a + 2.0 * wts[i] * Q @ xs[i]
    return C, gu, xs


def solve_direct(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float, *,
                 segment_s: float = 0.5, substeps: int = 5, u_guess: np.ndarray | None = None,
                 gtol: float = 1e-8, maxiter: int = 500) -> OptimalSolution:
    """Minimise C of (*) over a piecewise-constant rudder, held over segments of ``segment_s``.

    The plant is integrated by classical RK4 with ``substeps`` steps per segment; C uses the
    trapezoid rule on the RK4 nodes for x^T Q x and the exact integral R u_k^2 segment_s for
    the rudder, plus the terminal cost.  The gradient is the exact derivative of this discrete
    C (reverse-mode through the RK4 steps), so L-BFGS-B converges to the discrete optimum.
    The initial guess is the k = 1 law (LQR + wave feed-forward on the linear model) sampled at
    the segment midpoints.  Because u is restricted to piecewise-constant functions, C here is
    an upper bound (up to the RK4 error) on the continuous optimum of :func:`solve_tpbv`.
    """
    x0, w0 = _check_inputs(design, x0, w0, horizon_s)
    n_seg = int(round(horizon_s / segment_s))
    if n_seg < 1 or abs(n_seg * segment_s - horizon_s) > 1e-9 * horizon_s:
        raise ConfigError(f"segment_s = {segment_s!r}: expected a divisor of horizon_s = {horizon_s!r}")
    h, n, t_nodes, d_nodes, d_half = _rk4_setup(design, w0, horizon_s, n_seg, substeps)
    w_nodes = exosystem_trajectory(design.F, w0, t_nodes)
    setup = (h, n, t_nodes, d_nodes, d_half, w_nodes[-1])
    if u_guess is None:
        g1 = successive_approximation(design, x0, w0, horizon_s, min(0.01, segment_s / 10), 1)
        BtR = np.linalg.solve(design.R, design.model.B.reshape(1, -1))[0]
        u1 = -(g1.x[0] @ design.P.T + g1.w @ design.Pbar.T + g1.g[0]) @ BtR
        mids = (np.arange(n_seg) + 0.5) * segment_s
        u_guess = np.interp(mids, g1.t, u1)
    u_guess = np.asarray(u_guess, float)

    def obj(useg):
        C, gu, _ = _direct_cost(design, x0, useg, setup, substeps)
        if gu is None:
            return 1e30, np.zeros_like(useg)
        return C, gu

    opt = scipy.optimize.minimize(obj, u_guess, jac=True, method="L-BFGS-B",
                                  options={"gtol": gtol, "ftol": 1e-15, "maxiter": maxiter})
    C, gu, xs = _direct_cost(design, x0, opt.x, setup, substeps)
    u_nodes = np.repeat(opt.x, substeps)
    u_nodes = np.append(u_nodes, opt.x[-1])
    # J with the piecewise-constant u integrated exactly (the trapezoid on u_nodes would smear
    # the jumps): running cost / tf.
    wts = np.full(n + 1, h)
    wts[0] = wts[-1] = 0.5 * h
    run = float(np.einsum("n,ni,ij,nj->", wts, xs, design.Q, xs)
                + design.R[0, 0] * segment_s * np.sum(opt.x**2))
    gnorm = float(np.max(np.abs(gu))) if gu is not None else float("inf")
    return OptimalSolution(t_nodes, xs, u_nodes, w_nodes, None, run / horizon_s, C,
                           bool(opt.success) and np.isfinite(C), gnorm, 0.0, str(opt.message), n_seg)


# ----------------------------------------------------------------------------- comparison

def law_cost(design: OdrcDesign, closed, w0: np.ndarray) -> float:
    """Bolza cost C of (*) of a :class:`odrc.approx.ClosedLoop` result (inf if it diverged)."""
    if closed.diverged:
        return float("inf")
    w = exosystem_trajectory(design.F, np.asarray(w0, float), closed.t)
    return bolza_cost(design, closed.t, closed.x, closed.u, w)
