"""Controller design of the ODRC law: Riccati (20), Sylvester (21), gains (19), observer (28).

The exosystem enters the state as E w (x' = A x + B u + E w + f(x)) with E = D H: the paper's
scalar d = H w through its D (7), or a disturbance vector d = H w (p x 1) through a D of p
columns (strip theory: the sway force and yaw moment, D = [T^-1; 0]).

All functions are pure; they check their results and raise :class:`~odrc.errors.DesignError`
when a solution does not exist or is not what the theory promises.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .errors import ConfigError, DesignError
from .model import SwayYawModel

#: Default damping ratio of the observer poles (see :func:`observer_poles`).
OBSERVER_DAMPING = 0.7
#: Default ratio of each observer pole pair's natural frequency to its wave component's.
OBSERVER_SPEEDUP = 1.0


def _as_matrix(name: str, value, shape: tuple[int, int] | None = None) -> np.ndarray:
    arr = np.atleast_2d(np.asarray(value, dtype=float))
    if shape is not None and arr.shape != shape:
        raise ConfigError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: expected finite entries, got {arr.tolist()}")
    return arr


def relative_residual(residual: np.ndarray, *terms: np.ndarray) -> float:
    """||residual||_F / max(1, sum of ||term||_F): the scale-free size of an equation's error."""
    scale = max(1.0, sum(float(np.linalg.norm(t)) for t in terms))
    return float(np.linalg.norm(residual)) / scale


def solve_riccati(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """P > 0 of the algebraic Riccati equation A^T P + P A - P S P + Q = 0, eq. (20).

    S = B R^-1 B^T.  Solved with :func:`scipy.linalg.solve_continuous_are`; the solution is
    checked to be symmetric positive definite and stabilising (A - S P Hurwitz).

    Parameters
    ----------
    A : (n, n) array
    B : (n,) or (n, m) array
    Q : (n, n) array, symmetric positive semi-definite
    R : (m, m) array or scalar, positive definite
    """
    A = _as_matrix("A", A)
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    R = _as_matrix("R", R, (B.shape[1], B.shape[1]))
    Q = _as_matrix("Q", Q, (n, n))
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"Riccati equation (20) has no stabilising solution: {exc}") from exc
    P = 0.5 * (P + P.T)
    if np.min(np.linalg.eigvalsh(P)) <= 0:
        raise DesignError("Riccati solution (20) is not positive definite: is (A, Q^1/2) observable?")
    S = B @ np.linalg.solve(R, B.T)
    if np.max(np.linalg.eigvals(A - S @ P).real) >= 0:
        raise DesignError("Riccati solution (20) does not stabilise A - S P")
    return P


def riccati_residual(A, B, Q, R, P) -> float:
    """Relative residual of (20): ||A^T P + P A - P S P + Q|| / (||A^T P|| + ||P S P|| + ||Q||)."""
    n = np.shape(A)[0]
    B = np.asarray(B, float).reshape(n, -1)
    S = B @ np.linalg.solve(np.atleast_2d(R), B.T)
    res = A.T @ P + P @ A - P @ S @ P + Q
    return relative_residual(res, A.T @ P, P @ S @ P, Q)


def solve_feedforward_gain(A: np.ndarray, B: np.ndarray, R: np.ndarray, P: np.ndarray,
                           D: np.ndarray | None, F: np.ndarray, H: np.ndarray | None,
                           E: np.ndarray | None = None) -> np.ndarray:
    """P_bar of the Sylvester equation (A - S P)^T P_bar + P_bar F = -P E, eq. (21).

    E (n x 2N) is the exosystem's input to the state, x' = A x + B u + E w + f(x): the
    paper's E = D H (7), (15) with d = H w a scalar, or any D (n x p) times H (p x 2N) for a
    disturbance vector d = H w (e.g. the sway force and yaw moment of strip theory, d =
    [Y, N], D = [T^-1; 0]).  Give D and H (the right-hand side is then formed as
    (P D) H, as always) or E alone (D, H ignored).  Unique because A - S P is Hurwitz and F
    (undamped oscillators) has its spectrum on the imaginary axis, so no eigenvalue of
    (A - S P)^T is the negative of one of F.

    Returns
    -------
    P_bar : ndarray (n, 2N)
    """
    n = P.shape[0]
    B = np.asarray(B, float).reshape(n, -1)
    PE = _exo_input_times(P, n, D, H, E)
    F = _as_matrix("F", F, (PE.shape[1], PE.shape[1]))
    S = B @ np.linalg.solve(np.atleast_2d(R), B.T)
    Acl = A - S @ P
    try:
        Pbar = scipy.linalg.solve_sylvester(Acl.T, F, -PE)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"Sylvester equation (21) is singular: {exc}") from exc
    return Pbar


def _exo_input_times(P: np.ndarray, n: int, D, H, E) -> np.ndarray:
    """P E of (21): P @ E, or (P @ D) @ H when E is not given (the paper's order of operations)."""
    if E is not None:
        return P @ np.atleast_2d(np.asarray(E, float)).reshape(n, -1)
    D = np.asarray(D, float).reshape(n, -1)
    return P @ D @ np.atleast_2d(np.asarray(H, float))


def sylvester_residual(A, B, R, P, D, F, H, Pbar, E=None) -> float:
    """Relative residual of (21), with E = D H unless E is given."""
    n = P.shape[0]
    B = np.asarray(B, float).reshape(n, -1)
    S = B @ np.linalg.solve(np.atleast_2d(R), B.T)
    Acl = A - S @ P
    PE = _exo_input_times(P, n, D, H, E)
    res = Acl.T @ Pbar + Pbar @ F + PE
    return relative_residual(res, Acl.T @ Pbar, Pbar @ F, PE)


def observer_poles(frequencies_rad_s: np.ndarray, damping: float = OBSERVER_DAMPING,
                   speedup: float = OBSERVER_SPEEDUP) -> np.ndarray:
    """Poles of F - L H: one pair a omega_i (-zeta +- j sqrt(1 - zeta^2)) per wave component.

    The pair keeps the natural frequency of its oscillator (times ``speedup`` a) and adds
    damping zeta, so each component's estimate converges with time constant
    1 / (zeta a omega_i) -- 2.3 s and 1.4 s for the paper's 0.632 and 1.047 rad/s at
    zeta = 0.7 -- without the observer amplifying the noise of d far above the wave band.
    """
    w = np.asarray(frequencies_rad_s, dtype=float)
    if not 0.0 < damping < 1.0:
        raise ConfigError(f"observer.damping = {damping!r}: expected a number in (0, 1)")
    if not speedup > 0.0:
        raise ConfigError(f"observer.speedup = {speedup!r}: expected a number > 0")
    wn = speedup * w
    re = -damping * wn
    im = wn * np.sqrt(1.0 - damping**2)
    return np.concatenate([re + 1j * im, re - 1j * im])


def observer_gain(F: np.ndarray, H: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """L (2N x p) such that F - L H has the given poles, for the observer (28).

    H is (p x 2N): one row per measured disturbance (p = 1 in the paper).  Pole placement
    on the dual pair (F^T, H^T) with :func:`scipy.signal.place_poles`.  Needs (F, H)
    observable: distinct frequencies and no zero gain.
    """
    import scipy.signal  # here only: importing it costs ~0.8 s CPU, more than `odrc approx` computes

    H = np.atleast_2d(H)
    try:
        with warnings.catch_warnings():
            # With p > 1 outputs the YT method iterates on the freedom left after the poles, to
            # condition the eigenvectors; not converging there leaves a valid placement, whose
            # accuracy is checked below (the strip design's two outputs, Y and N, hit it).
            warnings.filterwarnings("ignore", message="Convergence was not reached", category=UserWarning)
            res = scipy.signal.place_poles(F.T, H.T, poles)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"observer poles cannot be placed (is (F, H) observable?): {exc}") from exc
    L = res.gain_matrix.T
    got = np.sort_complex(np.linalg.eigvals(F - L @ H))
    if np.max(np.abs(got - np.sort_complex(np.asarray(poles)))) > 1e-6 * max(1.0, np.max(np.abs(poles))):
        raise DesignError("observer pole placement is inaccurate: (F, H) is nearly unobservable")
    return L


def observer_gain_kalman(F: np.ndarray, H: np.ndarray, process_to_noise: float = 1.0) -> np.ndarray:
    """L of (28) as the steady-state Kalman gain of the exosystem (dual Riccati equation).

    F Sigma + Sigma F^T - Sigma H~^T H~ Sigma + q I = 0 with H~ = H / max|H| (so that the
    design does not depend on the units of d), and L = Sigma H~^T / max|H|.  With p > 1
    outputs (H of p rows) the same one scale and unit noise intensity for every output: a
    row normalised by its own largest entry would make a nearly silent output (the yaw moment
    of a beam sea) as trusted as the dominant one and amplify what is not modelled in it
    (``beam-current`` diverged that way).  F - L H is
    Hurwitz whenever (F, H) is observable.  Used when exact placement is ill-conditioned:
    with one output, placing 2N poles becomes numerically hopeless beyond a few components.

    Parameters
    ----------
    process_to_noise : float
        q, the ratio of process to measurement noise intensity; larger is faster.
    """
    H = np.atleast_2d(H)
    scale = float(np.max(np.abs(H)))
    if scale == 0.0:
        raise DesignError("observer: every wave gain is zero, so the exosystem is unobservable")
    Hn = H / scale
    try:
        Sigma = scipy.linalg.solve_continuous_are(F.T, Hn.T, process_to_noise * np.eye(F.shape[0]),
                                                  np.eye(H.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"observer Riccati equation has no stabilising solution: {exc}") from exc
    return Sigma @ Hn.T / scale


#: Largest number of wave components whose observer poles are placed exactly.
MAX_PLACED_COMPONENTS = 4


@dataclass(frozen=True)
class OdrcDesign:
    """Everything the ODRC law (19)/(27)/(29) needs, designed once.

    Attributes
    ----------
    model : SwayYawModel
    Q : (4, 4), R : (1, 1)
    F : (2N, 2N), H : (p, 2N)
        Wave exosystem (13)-(15): d = H w, p = 1 in the paper.
    P : (4, 4)
        Riccati solution (20).
    Pbar : (4, 2N)
        Sylvester solution (21).
    K : (1, 4)
        State feedback R^-1 B^T P (u = -K x - Kw w - R^-1 B^T g).
    Kw : (1, 2N)
        Feed-forward R^-1 B^T P_bar.
    L : (2N, p)
        Observer gain of (28).
    D : (4, p) or None
        Input of the disturbance vector d = H w to the state; None: the model's D (7), p = 1.
        The exosystem enters the state as E w, E = D H (:attr:`E`).
    """

    model: SwayYawModel
    Q: np.ndarray
    R: np.ndarray
    F: np.ndarray
    H: np.ndarray
    P: np.ndarray
    Pbar: np.ndarray
    K: np.ndarray
    Kw: np.ndarray
    L: np.ndarray
    D: np.ndarray | None = None

    @property
    def disturbance_input(self) -> np.ndarray:
        """D (4, p): the model's D as a column unless the design gives its own."""
        return self.model.D.reshape(-1, 1) if self.D is None else self.D

    @property
    def E(self) -> np.ndarray:
        """E = D H (4, 2N): the exosystem's input to the state, x' = A x + B u + E w + f (7), (15)."""
        return self.disturbance_input @ self.H

    @property
    def S(self) -> np.ndarray:
        """S = B R^-1 B^T."""
        B = self.model.B.reshape(-1, 1)
        return B @ np.linalg.solve(self.R, B.T)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of A - S P."""
        return np.linalg.eigvals(self.model.A - self.S @ self.P)

    @property
    def observer_poles(self) -> np.ndarray:
        """Eigenvalues of F - L H."""
        return np.linalg.eigvals(self.F - self.L @ self.H)

    def control(self, x: np.ndarray, w: np.ndarray, g: np.ndarray | None = None) -> float:
        """u_N = -R^-1 B^T [P x + P_bar w + g], eqs (27)/(29) (rad)."""
        u = -(self.K @ x + self.Kw @ w)
        if g is not None:
            u = u - np.linalg.solve(self.R, self.model.B.reshape(1, -1) @ g)
        return float(u[0])


def design_odrc(model: SwayYawModel, Q: np.ndarray, R: float | np.ndarray, F: np.ndarray,
                H: np.ndarray, observer_pole_set: np.ndarray | None = None,
                D: np.ndarray | None = None) -> OdrcDesign:
    """Design the ODRC: P (20), P_bar (21), K, Kw (19) and the observer gain L (28).

    Parameters
    ----------
    model : SwayYawModel
    Q : (4, 4) array
    R : scalar or (1, 1)
    F, H : exosystem of :func:`odrc.waves.exosystem`; H (p, 2N) when D is given
    observer_pole_set : array, optional
        Poles of F - L H; default :func:`observer_poles` of the exosystem's frequencies.
        They are placed exactly for up to :data:`MAX_PLACED_COMPONENTS` components; beyond
        that, or when placement is ill-conditioned, L is the Kalman gain of
        :func:`observer_gain_kalman` and the poles are whatever it gives (still Hurwitz;
        read them from ``OdrcDesign.observer_poles``).
    D : (4, p) array, optional
        Input of the disturbance vector d = H w (p components) to the state, so that the
        exosystem enters as E w with E = D H; default the model's D (7) with p = 1, the
        paper's scalar d.  E.g. strip theory: d = [Y, N], D = [T^-1; 0]
        (:func:`odrc.scenario_objects.build_design`).
    """
    Q = _as_matrix("Q", Q, (4, 4))
    R = _as_matrix("R", R, (1, 1))
    if R[0, 0] <= 0:
        raise ConfigError(f"R = {R[0, 0]!r}: expected a number > 0")
    P = solve_riccati(model.A, model.B, Q, R)
    F = np.asarray(F, dtype=float).reshape(np.shape(F)[0], np.shape(F)[0])
    if D is not None:
        D = np.asarray(D, dtype=float)
        if D.ndim != 2 or D.shape[0] != 4 or not np.all(np.isfinite(D)):
            raise ConfigError(f"D: expected a finite (4, p) array, got shape {D.shape}")
    p = 1 if D is None else D.shape[1]
    H = np.asarray(H, dtype=float).reshape(p, F.shape[0])
    Bt = model.B.reshape(1, -1)
    K = np.linalg.solve(R, Bt @ P)
    if F.shape[0] == 0:  # calm water: no exosystem, no feed-forward, no observer
        empty = np.zeros((4, 0))
        return OdrcDesign(model, Q, R, F, H, P, empty, K, np.zeros((1, 0)), np.zeros((0, p)), D)
    Pbar = solve_feedforward_gain(model.A, model.B, R, P, model.D if D is None else D, F, H)
    Kw = np.linalg.solve(R, Bt @ Pbar)
    n = F.shape[0] // 2
    if observer_pole_set is None:
        freqs = np.sqrt(np.maximum(-np.diag(F[n:, :n]), 0.0))
        observer_pole_set = observer_poles(freqs)
    L = None
    if n <= MAX_PLACED_COMPONENTS:
        try:
            L = observer_gain(F, H, np.asarray(observer_pole_set))
        except DesignError:
            L = None
    if L is None:  # many components, or nearly unobservable: fall back to the Kalman gain
        L = observer_gain_kalman(F, H)
    return OdrcDesign(model, Q, R, F, H, P, Pbar, K, Kw, L, D)
