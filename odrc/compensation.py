"""Convergent solvers of the TPBV problem (18) in the law's own parametrisation, and index (16).

The paper's successive approximation (25)-(26) (:func:`odrc.approx.successive_approximation`,
``method = "paper"``) is a Picard iteration on the whole two-point boundary-value problem: x^(k)
of (26) feels f(x^(k-1)), not f(x^(k)), and g^(k) of (25) feels f_x^T(x^(k-1)) [.. + g^(k-1)].
On the paper's case it diverges.  This module minimises the cost of the law instead.

The law and its cost
--------------------
The law (27) is u = -R^-1 B^T [P x + P_bar w + g(t)] = -K x - K_w w - nu(t), nu = R^-1 B^T g:
only the scalar signal nu(t) acts.  Its cost is the Bolza cost C of :mod:`odrc.optimal`,

    C(nu) = int_0^tf (x^T Q x + R u^2) dt + x(tf)^T P x(tf) + 2 x(tf)^T P_bar w(tf),        (*)

with x the closed loop of the nonlinear plant (7) under the law.  Stationarity of C in nu is
exactly (18) (the closed-loop costate then equals lambda = P x + P_bar w + g), so the minimum
of C is the solve_bvp optimum of :func:`odrc.optimal.solve_tpbv`.  Completing the square with
(20)-(21) shows that, for f = 0, C(nu) = C(0) + int R nu^2 dt: in this parametrisation the
Hessian of the linear problem is 2 R times the identity, so Newton-type methods preconditioned
by 1 / (2 R) see only the nonlinear part -- which is why they converge in a few steps.

Transcription
-------------
Grid t_n = n h, n = 0..M, as in :mod:`odrc.approx`.  The closed loop is discretised with the
same zero-order hold of A_cl = A - S P as (26), the input held over [t_n, t_{n+1}] being the mean
of its end samples, now including f at both ends (implicit, second order in h):

    r_n = x_{n+1} - Phi x_n - Gamma [ (E w + f(x) - B nu)_n + (E w + f(x) - B nu)_{n+1} ] / 2 = 0,

E = D H - S P_bar, and C is the trapezoid rule of (16) on the grid plus the terminal cost (what
:func:`odrc.optimal.bolza_cost` computes).  Every quantity below is the exact derivative of this
discrete C, so line searches and Newton steps are consistent to rounding:

* :meth:`ClosedLoopTranscription.simulate` -- the closed loop: Newton's method on the whole
  trajectory (block-bidiagonal Jacobian), falling back to shorter windows when it fails;
* :meth:`ClosedLoopTranscription.gradient` -- dC/dnu by the discrete adjoint of the scheme;
* :meth:`ClosedLoopTranscription.hessp` -- the exact Hessian times a vector (second-order
  adjoint: tangent forward, adjoint backward, with the Hessian of eta^T f).

Each of these is one or two time-varying linear recursions z_{n+1} = M_n z_n + s_n, solved in
one call to the BLAS banded triangular solver (:func:`odrc.approx.affine_recursion`), so no Python loop
runs over time steps.

Methods (:func:`solve_compensation`)
------------------------------------
``"relaxed"``: relaxed successive approximation.  (25) is solved along the current law's own
closed loop x_k with the bracket taken at the new iterate, i.e. g_new = lambda_k - P x_k -
P_bar w with lambda_k the closed-loop costate of the law (the paper's lagged bracket
f_x^T [.. + g^(k-1)] would not guarantee descent).  Then R^-1 B^T (g_new - g_k) =
-(2 R)^-1 dC/dnu (a density in t); on the grid the step uses the exact discrete gradient,
nu_new = nu_k - dC/dnu_n / (2 R w_n), w_n the trapezoid weights.  g <- g + a (g_new - g) is
thus a preconditioned steepest-descent step; a starts at min(1, 2 a_prev) and is halved until
Armijo's sufficient decrease holds, so C never increases.
``"newton"``: Newton's method on C(nu) -- the quasilinearisation of (18) about the current
closed loop, its Riccati sweep replaced by preconditioned conjugate gradients
(:func:`scipy.sparse.linalg.cg`) on exact Hessian-vector products; gradient step when the
Newton direction is not a descent direction; the same Armijo backtracking.

Warm start and rudder limit (for receding-horizon use): ``nu0`` starts the iteration from a
given compensation (e.g. the previous plan shifted in time); ``rudder_limit_rad`` adds the
exterior penalty rho int max(0, |u| - u_max)^2 dt to C (smooth, C^1), so the optimisation
itself keeps |u| near u_max (within a margin that shrinks like 1 / rho).

Nothing here imports mujoco.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .approx import (DIVERGENCE_NORM, ClosedLoop, affine_recursion, exosystem_trajectory, horizon_grid,
                     propagate_held, zoh_matrices)
from .design import OdrcDesign
from .errors import ConfigError
from .model import nonlinear_basis_jacobian

METHODS: tuple[str, ...] = ("paper", "relaxed", "newton")

#: Armijo constant of the line search (sufficient decrease c1 a g^T p).
ARMIJO_C1 = 1e-4
#: A failed line search counts as convergence only below this preconditioned gradient (rad).
LINE_SEARCH_FLOOR = 1e-6
#: Shortest window (steps) of the trajectory Newton solver before a run is declared divergent.
MIN_WINDOW_STEPS = 8
#: A cold closed-loop simulation first runs on a grid this many times coarser (when the grid
#: divides and the coarse grid keeps at least COARSE_MIN_STEPS steps) for its initial guess.
COARSE_FACTOR = 5
COARSE_MIN_STEPS = 400


# ----------------------------------------------------------------------------- recursions

def _pair_sum(y: np.ndarray) -> np.ndarray:
    """(y_{n-1} + y_n) for n = 0..M from y_0..y_{M-1}, with y_{-1} = y_M = 0."""
    out = np.zeros((y.shape[0] + 1,) + y.shape[1:])
    out[:-1] += y
    out[1:] += y
    return out


# ----------------------------------------------------------------------------- Hessian of f

def basis_hessian(v: np.ndarray, r: np.ndarray, reading: str) -> np.ndarray:
    """d^2 phi_j / d(v, r)^2 of :func:`odrc.model.nonlinear_basis`, shape v.shape + (4, 2, 2).

    Signed reading: d^2(v|v|)/dv^2 = 2 sign(v), d^2(r|r|)/dr^2 = 2 sign(r),
    d^2(v|r|)/dv dr = sign(r), d^2(|v| r)/dv dr = sign(v); the Dirac terms at v = 0 or r = 0
    (e.g. d^2(v|r|)/dr^2 = 2 v delta(r)) are dropped.
    """
    v = np.asarray(v, float)
    shape = v.shape
    Hs = np.zeros(shape + (4, 2, 2))
    if reading == "signed":
        sv, sr = np.sign(v), np.sign(np.asarray(r, float))
        Hs[..., 0, 0, 0] = 2 * sv
        Hs[..., 1, 1, 1] = 2 * sr
        Hs[..., 2, 0, 1] = Hs[..., 2, 1, 0] = sr
        Hs[..., 3, 0, 1] = Hs[..., 3, 1, 0] = sv
    elif reading == "squares":
        Hs[..., 0, 0, 0] = 2.0
        Hs[..., 1, 1, 1] = 2.0
        Hs[..., 2, 0, 1] = Hs[..., 2, 1, 0] = 1.0
        Hs[..., 3, 0, 1] = Hs[..., 3, 1, 0] = 1.0
    else:
        raise ConfigError(f"reading = {reading!r}: expected one of signed, squares")
    return Hs


def costate_hessian(design: OdrcDesign, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """d/dx [f_x^T(x) lambda], shape (..., 4, 4): the Hessian of lambda^T f(x)."""
    x = np.asarray(x, float)
    lam = np.asarray(lam, float)
    G = design.model.G
    c = lam[..., :2] @ G                                 # (..., 4): sum_i lam_i G_ij
    Hb = basis_hessian(x[..., 0], x[..., 1], design.model.reading)   # (..., 4, 2, 2)
    out = np.zeros(x.shape[:-1] + (4, 4))
    out[..., :2, :2] = np.einsum("...j,...jab->...ab", c, Hb)
    return out


# ----------------------------------------------------------------------------- transcription

@dataclass
class _Linearisation:
    """Factors of the scheme's Jacobian at one closed-loop trajectory (see ``_linearise``)."""

    X: np.ndarray
    Mf: np.ndarray        # D_{n+1}^-1 L_n, n = 0..M-1 (forward tangent)
    Mb: np.ndarray        # Mf_m^T for m = M-1..1 (backward adjoint, reversed time)
    Y: np.ndarray         # Y_m with D_m^-1 = I + [U Y_m | 0], m = 1..M
    DinvGB: np.ndarray    # D_{n+1}^-1 Gamma B, n = 0..M-1
    y: np.ndarray | None = None       # discrete adjoint y_0..y_{M-1}
    W2: np.ndarray | None = None      # (M+1, 2, 2) Hessian of eta^T f in (v, r)
    Huu: np.ndarray | None = None     # (M+1,) d^2 C / du^2 per node (weights included)


class ClosedLoopTranscription:
    """The discrete closed loop of the law (27) on a grid, its cost C and derivatives in nu.

    Parameters
    ----------
    design : OdrcDesign
    x0 : (4,) initial state
    w0 : (2N,) initial exosystem state
    t : (M+1,) uniform grid (s), t[0] = 0
    rudder_limit_rad : float, optional
        |u| limit enforced by the exterior penalty ``rudder_penalty`` int max(0, |u| - limit)^2.
    rudder_penalty : float
        rho of the penalty (per rad^2 s).
    """

    def __init__(self, design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, t: np.ndarray, *,
                 rudder_limit_rad: float | None = None, rudder_penalty: float = 1e4):
        self.design = design
        self.model = design.model
        self.t = np.asarray(t, float)
        self.x0 = np.asarray(x0, float)
        if self.t.ndim != 1 or self.t.size < 2:
            raise ConfigError(f"t: expected a grid of at least 2 points, got shape {self.t.shape}")
        h = self.t[1] - self.t[0]
        if not h > 0 or np.max(np.abs(np.diff(self.t) - h)) > 1e-9 * max(1.0, abs(self.t[-1])):
            raise ConfigError("t: expected a uniform increasing grid")
        if rudder_limit_rad is not None and not rudder_limit_rad > 0:
            raise ConfigError(f"rudder_limit_rad = {rudder_limit_rad!r}: expected a number > 0 or None")
        if not rudder_penalty > 0:
            raise ConfigError(f"rudder_penalty = {rudder_penalty!r}: expected a number > 0")
        self.h = h
        m, P, Pbar, S = design.model, design.P, design.Pbar, design.S
        self.Phi, self.Gam = zoh_matrices(m.A - S @ P, h)
        self.w = exosystem_trajectory(design.F, np.asarray(w0, float), self.t)
        E = design.E - S @ Pbar                      # exosystem input E = D H
        Ew = self.w @ E.T
        self.cE = 0.5 * (Ew[1:] + Ew[:-1]) @ self.Gam.T          # Gamma (E w) held
        self.GB = self.Gam @ m.B
        self.K = design.K[0]
        self.Kww = self.w @ design.Kw[0]
        om = np.full(self.t.size, h)
        om[0] = om[-1] = 0.5 * h
        self.om = om                                             # trapezoid weights
        self.R = float(design.R[0, 0])
        self.Q = design.Q
        self.U = 0.5 * self.Gam[:, :2]                           # f acts on (v, r) only
        self.u_max = rudder_limit_rad
        self.rho = float(rudder_penalty)
        self.precond = 1.0 / (2.0 * self.R * om)                 # inverse Hessian of f = 0
        self.lin: _Linearisation | None = None
        self.w0 = np.asarray(w0, float)
        self._coarse: ClosedLoopTranscription | None = None

    # -- pieces of the model ------------------------------------------------------------
    def _f_and_jac(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """f(X) (.., 4) and its (v, r) Jacobian block F2 (.., 2, 2)."""
        f = self.model.f(X)
        return f, self.model.G @ nonlinear_basis_jacobian(X[:, 0], X[:, 1], self.model.reading)

    def _held_input(self, nu: np.ndarray) -> np.ndarray:
        return self.cE - np.outer(0.5 * (nu[1:] + nu[:-1]), self.GB)

    def _woodbury(self, F2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Y = Z^-1 F2 with Z = I - F2 U[:2], so that D^-1 = I + [U Y | 0] (D = I - Gamma F / 2).

        F = f_x has only its (v, r) block F2, hence Woodbury's identity with U = Gamma[:, :2] / 2.
        Returns (Y, det Z); det Z near 0 means the implicit step is not solvable.
        """
        Z = np.eye(2) - F2 @ self.U[:2]
        det = Z[:, 0, 0] * Z[:, 1, 1] - Z[:, 0, 1] * Z[:, 1, 0]
        Zi = np.empty_like(Z)
        with np.errstate(all="ignore"):
            Zi[:, 0, 0], Zi[:, 1, 1] = Z[:, 1, 1] / det, Z[:, 0, 0] / det
            Zi[:, 0, 1], Zi[:, 1, 0] = -Z[:, 0, 1] / det, -Z[:, 1, 0] / det
        return Zi @ F2, det

    def _forward_matrices(self, F2: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Mf_n = D_{n+1}^-1 L_n, n = 0..M-1, with L_n = Phi + Gamma F_n / 2 (F2 and Y at n = 0..M)."""
        L = np.broadcast_to(self.Phi, (F2.shape[0] - 1, 4, 4)).copy()
        L[:, :, :2] += self.U @ F2[:-1]
        return L + self.U @ (Y[1:] @ L[:, :2, :])

    def _apply_dinv(self, Y: np.ndarray, r: np.ndarray) -> np.ndarray:
        """D^-1 r for r of shape (n, 4) (Y of the same n)."""
        return r + (Y @ r[:, :2, None])[:, :, 0] @ self.U.T

    # -- the closed loop ----------------------------------------------------------------
    def _newton_window(self, X: np.ndarray, cin: np.ndarray, a: int, b: int, maxit: int = 20) -> bool:
        """Newton on X[a+1..b] with X[a] fixed; True when converged (X updated in place).

        The Jacobian is refreshed only when the last step shrank by less than 3x (a chord
        method between refreshes): each refresh costs about as much as two plain steps.
        The step tolerance 1e-9 (relative) leaves an error of order its square.
        """
        Phi, Gam = self.Phi, self.Gam
        Mf = Y = None
        last = np.inf
        for _ in range(maxit):
            Xw = X[a:b + 1]
            if Mf is None:
                f, F2 = self._f_and_jac(Xw)
                Y, det = self._woodbury(F2)
                if not np.all(np.isfinite(det)) or np.min(np.abs(det)) < 1e-8:
                    return False
                Mf = self._forward_matrices(F2, Y)
            else:
                f = self.model.f(Xw)
            r = Xw[1:] - Xw[:-1] @ Phi.T - 0.5 * (f[1:] + f[:-1]) @ Gam.T - cin[a:b]
            dX = affine_recursion(Mf, -self._apply_dinv(Y[1:], r))
            X[a + 1:b + 1] += dX
            step = float(np.max(np.abs(dX)))
            if not np.isfinite(step) or np.max(np.abs(X[a + 1:b + 1])) > 10 * DIVERGENCE_NORM:
                return False
            if step <= 1e-9 * (1.0 + float(np.max(np.abs(X[a:b + 1])))):
                return True
            if step > 0.3 * last:
                Mf = None
            last = step
        return False

    def simulate(self, nu: np.ndarray, guess: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """Closed loop x_0..x_M under nu; returns (X, diverged).

        Newton on the whole trajectory from ``guess`` (default: the response with f = 0);
        a window that fails is replaced by the f = 0 response from its first state and split
        in two.  Diverged means |x| > :data:`odrc.approx.DIVERGENCE_NORM` somewhere, or a
        window of :data:`MIN_WINDOW_STEPS` steps that Newton cannot solve (a finite escape).
        """
        nu = np.asarray(nu, float)
        cin = self._held_input(nu)
        M = self.t.size - 1
        if guess is None and M >= COARSE_FACTOR * COARSE_MIN_STEPS and M % COARSE_FACTOR == 0:
            # a first guess from the grid COARSE_FACTOR times coarser, interpolated: the fine
            # Newton then starts within O(H^2) of its solution
            if self._coarse is None:
                self._coarse = ClosedLoopTranscription(self.design, self.x0, self.w0, self.t[::COARSE_FACTOR])
            Xc, div = self._coarse.simulate(nu[::COARSE_FACTOR])
            if not div:
                guess = np.column_stack([np.interp(self.t, self._coarse.t, Xc[:, i]) for i in range(4)])
        if guess is None:
            X = propagate_held(self.Phi, np.eye(4), self.x0, cin)
        else:
            X = np.array(guess, dtype=float)
        X[0] = self.x0
        stack = [(0, M)]
        while stack:
            a, b = stack.pop()
            if self._newton_window(X, cin, a, b):
                if np.max(np.abs(X[a:b + 1])) > DIVERGENCE_NORM:
                    return X, True
                continue
            if b - a <= MIN_WINDOW_STEPS:
                return X, True
            X[a + 1:] = propagate_held(self.Phi, np.eye(4), X[a], cin[a:])[1:]
            mid = (a + b) // 2
            stack.extend([(mid, b), (a, mid)])
        return X, False

    def cost(self, X: np.ndarray, nu: np.ndarray) -> tuple[float, float, np.ndarray]:
        """(C, J, u): Bolza cost (*) (with the rudder penalty if any), index (16), rudder."""
        u = -(X @ self.K) - self.Kww - nu
        run = float(np.einsum("n,ni,ij,nj->", self.om, X, self.Q, X) + self.R * np.sum(self.om * u * u))
        xN = X[-1]
        C = run + float(xN @ self.design.P @ xN + 2.0 * xN @ self.design.Pbar @ self.w[-1])
        if self.u_max is not None:
            ex = np.maximum(np.abs(u) - self.u_max, 0.0)
            C += self.rho * float(np.sum(self.om * ex * ex))
        return C, run / (self.t[-1] - self.t[0]), u

    # -- derivatives ----------------------------------------------------------------------
    def _linearise(self, X: np.ndarray) -> _Linearisation:
        _, F2 = self._f_and_jac(X)
        Y, _ = self._woodbury(F2)
        Mf = self._forward_matrices(F2, Y)
        Mb = np.swapaxes(Mf[1:], 1, 2)[::-1]                # Mf_m^T, m = M-1..1
        Y1 = Y[1:]
        DinvGB = self._apply_dinv(Y1, np.broadcast_to(self.GB, (Y1.shape[0], 4)))
        return _Linearisation(X, Mf, Mb, Y1, DinvGB)

    def _backward(self, lin: _Linearisation, q: np.ndarray) -> np.ndarray:
        """y_0..y_{M-1} of J^T y = q (q for x_1..x_M, J the scheme's Jacobian in x_1..x_M).

        Column x_m of J^T y = q reads D_m^T y_{m-1} - L_m^T y_m = q_m (y_M = 0).  With
        p_m = D_m^T y_{m-1}: p_M = q_M, p_m = q_m + (D_{m+1}^-1 L_m)^T p_{m+1}, a recursion
        backward in time with the transposed forward matrices.
        """
        p = np.empty_like(q)
        p[-1] = q[-1]
        if q.shape[0] > 1:
            p[:-1] = affine_recursion(lin.Mb, q[-2::-1], q[-1])[::-1]
        y = p.copy()                                        # y_{m-1} = D_m^-T p_m
        y[:, :2] += (np.swapaxes(lin.Y, 1, 2) @ (p @ self.U)[:, :, None])[:, :, 0]
        return y

    def _du(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """dC/du and d^2C/du^2 per node, trapezoid weights included."""
        cu = 2.0 * self.om * self.R * u
        huu = 2.0 * self.om * self.R
        if self.u_max is not None:
            ex = np.maximum(np.abs(u) - self.u_max, 0.0)
            cu = cu + 2.0 * self.om * self.rho * ex * np.sign(u)
            huu = huu + 2.0 * self.om * self.rho * (ex > 0)
        return cu, huu

    def gradient(self, X: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """dC/dnu_n, n = 0..M, at the closed loop X of nu (exact derivative of the discrete C).

        Also keeps the linearisation, the adjoint and the Lagrangian's Hessian for
        :meth:`hessp` and :meth:`costate`.
        """
        lin = self._linearise(X)
        _, _, u = self.cost(X, nu)
        cu, huu = self._du(u)
        q = 2.0 * self.om[:, None] * (X @ self.Q.T) - cu[:, None] * self.K[None, :]
        q[-1] += 2.0 * self.design.P @ X[-1] + 2.0 * self.design.Pbar @ self.w[-1]
        y = self._backward(lin, q[1:])
        ys = _pair_sum(y)
        eta = 0.5 * ys @ self.Gam                            # weight of f(x_m) in -y^T r
        lin.y = y
        lin.Huu = huu
        lin.W2 = costate_hessian(self.design, X, eta)[:, :2, :2]   # Hessian of eta^T f
        self.lin = lin
        return -cu - 0.5 * ys @ self.GB

    def tangent(self, p: np.ndarray) -> np.ndarray:
        """dX/dnu p at the last :meth:`gradient` point, shape (M+1, 4)."""
        lin = self.lin
        s = -0.5 * (p[1:] + p[:-1])[:, None] * lin.DinvGB
        dX = np.zeros((self.t.size, 4))
        dX[1:] = affine_recursion(lin.Mf, s)
        return dX

    def hessp(self, p: np.ndarray) -> np.ndarray:
        """d^2C/dnu^2 p at the last :meth:`gradient` point (second-order adjoint)."""
        lin = self.lin
        dX = self.tangent(p)
        huu = lin.Huu
        du = dX @ self.K + p                                # -(change of u)
        rX = 2.0 * self.om[:, None] * (dX @ self.Q.T) + (huu * du)[:, None] * self.K[None, :]
        rX[:, :2] += (lin.W2 @ dX[:, :2, None])[:, :, 0]
        rX[-1] += 2.0 * self.design.P @ dX[-1]
        dy = self._backward(lin, rX[1:])
        return huu * du - 0.5 * _pair_sum(dy) @ self.GB

    def costate(self) -> np.ndarray:
        """lambda_n of (18) (half the usual costate) from the last adjoint, shape (M+1, 4).

        The adjoint y_n of step n lives at t_n + h/2 and is twice lambda; nodes take the mean
        of their two neighbours, the end nodes their one neighbour and (at tf) the terminal
        condition lambda(tf) = P x(tf) + P_bar w(tf).
        """
        y, X = self.lin.y, self.lin.X
        lam = np.empty((self.t.size, 4))
        lam[1:-1] = 0.25 * (y[:-1] + y[1:])
        lam[0] = 0.5 * y[0]
        lam[-1] = self.design.P @ X[-1] + self.design.Pbar @ self.w[-1]
        return lam

    def g_of(self, nu: np.ndarray) -> np.ndarray:
        """The minimum-norm g with R^-1 B^T g = nu (the part of g the law (27) sees)."""
        B = self.model.B
        return np.outer(nu, B * (self.R / float(B @ B)))


def closed_loop_discrete(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, t: np.ndarray,
                         g: np.ndarray | None = None) -> ClosedLoop:
    """The law (27) on the nonlinear plant (7), by the transcription above (no solve_ivp).

    Same contract as :func:`odrc.approx.closed_loop` (``g`` on the grid ``t``, None for the
    k = 1 law), at a small fraction of its cost; the scheme is second order in the grid step.
    """
    tr = ClosedLoopTranscription(design, x0, w0, t)
    BtR = np.linalg.solve(design.R, design.model.B.reshape(1, -1))[0]
    nu = np.zeros(tr.t.size) if g is None else np.asarray(g, float) @ BtR
    with np.errstate(all="ignore"):
        X, diverged = tr.simulate(nu)
    if diverged:
        return ClosedLoop(tr.t, X, np.array([]), float("inf"), True)
    _, J, u = tr.cost(X, nu)
    return ClosedLoop(tr.t, X, u, J, False)


# ----------------------------------------------------------------------------- methods

@dataclass
class CompensationResult:
    """Outcome of :func:`solve_compensation`; iterate k = 1 is the starting law.

    Attributes
    ----------
    method : "relaxed" or "newton"
    t : (M+1,) grid (s);  w : (M+1, 2N) exosystem state
    x : list of (M+1, 4) closed-loop trajectories of the laws, k = 1..N
    g : list of (M+1, 4) compensations (minimum-norm g with R^-1 B^T g = nu_k)
    nu : list of (M+1,) R^-1 B^T g_k (rad), what the law applies
    J : list of index (16) of each law on the nonlinear plant
    C : list of Bolza cost (*) of each law (non-increasing)
    grad_norm : list of max_n |dC/dnu_n| / (2 R w_n), the preconditioned gradient
    step : list of the accepted step a (k >= 2; None for k = 1)
    inner : list of CG iterations (newton) of each step (k >= 2)
    elapsed_s : list of the wall time (s) from the start until law k was evaluated
    cpu_s : list of the process CPU time (s) from the start until law k was evaluated (the
        fairer measure on a shared machine)
    lam : (M+1, 4) costate lambda of (18) at the last iterate
    converged : bool;  message : str
    diverged_at : None, or 1 when the starting law's closed loop diverged
    wall_s : wall time of the iterations (s), design excluded
    """

    method: str
    t: np.ndarray
    w: np.ndarray
    x: list = field(default_factory=list)
    g: list = field(default_factory=list)
    nu: list = field(default_factory=list)
    J: list = field(default_factory=list)
    C: list = field(default_factory=list)
    grad_norm: list = field(default_factory=list)
    step: list = field(default_factory=list)
    inner: list = field(default_factory=list)
    elapsed_s: list = field(default_factory=list)
    cpu_s: list = field(default_factory=list)
    lam: np.ndarray | None = None
    converged: bool = False
    message: str = ""
    diverged_at: int | None = None
    wall_s: float = 0.0


def solve_compensation(design: OdrcDesign, x0: np.ndarray, w0: np.ndarray, horizon_s: float, dt_s: float, *,
                       method: str = "newton", max_iterations: int = 20, rtol: float = 1e-10,
                       gtol: float = 1e-8, nu0: np.ndarray | None = None,
                       rudder_limit_rad: float | None = None, rudder_penalty: float = 1e4) -> CompensationResult:
    """Minimise C of the law (27) over nu(t): the convergent solvers of (18), module docstring.

    Parameters
    ----------
    design : OdrcDesign
    x0 : (4,) initial state;  w0 : (2N,) initial exosystem state
    horizon_s, dt_s : float
        Horizon and grid step (s), the grid of :func:`odrc.approx.successive_approximation`.
    method : {"relaxed", "newton"}
    max_iterations : int
        Largest number of laws k = 1..N (N - 1 steps).
    rtol : float
        Stop when a step lowers C by less than ``rtol`` C.
    gtol : float
        Stop when the preconditioned gradient max_n |dC/dnu_n| / (2 R w_n) (rad) is below it.
    nu0 : (M+1,), optional
        Starting compensation R^-1 B^T g (warm start); default 0, the k = 1 law.
    rudder_limit_rad, rudder_penalty : optional exterior penalty on |u| (module docstring).
    """
    if method not in ("relaxed", "newton"):
        raise ConfigError(f"method = {method!r}: expected one of relaxed, newton")
    if not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 1):
        raise ConfigError(f"max_iterations = {max_iterations!r}: expected an integer >= 1")
    x0, w0, t = horizon_grid(design, x0, w0, horizon_s, dt_s)
    if nu0 is not None:
        nu0 = np.asarray(nu0, float)
        if nu0.shape != t.shape:
            raise ConfigError(f"nu0: expected shape {t.shape}, got {nu0.shape}")
    start, cpu_start = time.perf_counter(), time.process_time()
    tr = ClosedLoopTranscription(design, x0, w0, t, rudder_limit_rad=rudder_limit_rad,
                                 rudder_penalty=rudder_penalty)
    import scipy.sparse.linalg  # only here: the evaluation of laws does not need it

    res = CompensationResult(method, t, tr.w)
    nu = np.zeros(t.size) if nu0 is None else nu0.copy()
    with np.errstate(all="ignore"):
        X, diverged = tr.simulate(nu)
    if diverged:
        res.diverged_at = 1
        res.message = "the closed loop of the starting law diverged"
        res.wall_s = time.perf_counter() - start
        return res
    C, J, _ = tr.cost(X, nu)

    def record(X, nu, C, J, a, inner):
        res.x.append(X)
        res.nu.append(nu)
        res.g.append(tr.g_of(nu))
        res.C.append(C)
        res.J.append(J)
        res.step.append(a)
        res.inner.append(inner)
        res.elapsed_s.append(time.perf_counter() - start)
        res.cpu_s.append(time.process_time() - cpu_start)

    record(X, nu, C, J, None, None)
    a_prev = 1.0
    n = t.size
    while True:
        grad = tr.gradient(X, nu)
        gnorm = float(np.max(np.abs(grad * tr.precond)))
        res.grad_norm.append(gnorm)
        if gnorm < gtol:
            res.converged, res.message = True, f"preconditioned gradient {gnorm:.2g} < {gtol:g}"
            break
        if len(res.C) >= max_iterations:
            res.message = f"stopped after {max_iterations} laws"
            break
        inner = 0
        p = -tr.precond * grad
        if method == "newton":
            counter = [0]

            def matvec(v):
                counter[0] += 1
                return tr.hessp(v)

            H = scipy.sparse.linalg.LinearOperator((n, n), matvec=matvec, dtype=float)
            Pc = scipy.sparse.linalg.LinearOperator((n, n), matvec=lambda v: tr.precond * v, dtype=float)
            forcing = min(1e-2, gnorm)
            pn, _ = scipy.sparse.linalg.cg(H, -grad, M=Pc, rtol=forcing, maxiter=50)
            inner = counter[0]
            if np.all(np.isfinite(pn)) and grad @ pn < 0:
                p = pn
            a = 1.0
        else:
            a = min(1.0, 2.0 * a_prev)
        slope = float(grad @ p)
        dX = tr.tangent(p)
        accepted = False
        for _ in range(40):
            nu_try = nu + a * p
            with np.errstate(all="ignore"):
                X_try, div = tr.simulate(nu_try, X + a * dX)
            if not div:
                C_try, J_try, _ = tr.cost(X_try, nu_try)
                if C_try <= C + ARMIJO_C1 * a * slope:
                    accepted = True
                    break
            a *= 0.5
        if not accepted:
            # at the precision floor no step can lower C any more; elsewhere the direction failed
            res.converged = gnorm < LINE_SEARCH_FLOOR
            res.message = (f"no step lowers C (preconditioned gradient {gnorm:.2g}"
                           + (", the optimum to rounding)" if res.converged else ", not converged)"))
            break
        decrease = C - C_try
        X, nu, C, J, a_prev = X_try, nu_try, C_try, J_try, a
        record(X, nu, C, J, a, inner)
        if decrease <= rtol * abs(C):
            res.converged, res.message = True, f"C fell by {decrease / abs(C):.2g} C <= rtol"
            res.grad_norm.append(float(np.max(np.abs(tr.gradient(X, nu) * tr.precond))))
            break
    res.lam = tr.costate()
    res.wall_s = time.perf_counter() - start
    return res
