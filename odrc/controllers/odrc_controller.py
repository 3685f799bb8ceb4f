"""The ODRC heading controller, eqs (27)-(29), with oracle or observed wave state.

    u = -R^-1 B^T [P x + P_bar w_hat + g(t)]          (29), clipped to the rudder limit

x = [v, r, psi_e, psi_I] from the measurement (psi_I integrated here, trapezoid with
anti-windup), w_hat the exosystem state: the plant's true w (``mode="oracle"``) or the
observer's estimate (``mode="observer"``, :mod:`odrc.controllers.observer`).

Nonlinear compensation g (Remark 4):

* ``"none"``: g = 0, i.e. the k = 1 law (LQR feedback plus wave feed-forward).
* ``"receding"``: every ``replan_s`` the successive approximation (25)-(26)
  (:func:`odrc.approx.successive_approximation`) runs from the current (x, w_hat) over
  ``horizon_s`` on a grid ``plan_dt_s`` and g^(N)(t - t_plan) is applied until the next
  replan.  N follows Remark 3 (:func:`select_order`): the first k whose relative change of
  J_approx is below ``eps``; if J_approx grows, the iteration diverges, or ``max_iterations``
  is reached first, the best k seen is kept (k = 1 means g = 0) and the event is counted in
  :class:`ReplanStats`.

Default ``"none"`` (:data:`DEFAULT_COMPENSATION`), on evidence, not cost.  A replan (horizon
20 s, grid 0.05 s) costs about 1-2 ms median, 5-6 ms at the 90th percentile, on the 2-core
test machine with single-threaded OpenBLAS (``OPENBLAS_NUM_THREADS=1``); with OpenBLAS's
default threading and other processes running, the same replan took 20-45 ms, most of a
0.05 s control period.  But it buys nothing here: in the paper setup (printed model, signed
reading, H = [12.06, 16.01]) J_approx grows at k = 2 in every replan, so the safeguard keeps
g = 0 and the commands equal the uncompensated law's; in calm water from psi_e = 0.5-1 rad it
selects N = 2 and the closed-loop index ranged from 0.5 % lower to 4 % higher than with g = 0
(mean cost 1.6-2.4 ms per replan in those runs).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..approx import successive_approximation
from ..design import OdrcDesign
from ..errors import ConfigError, check_range
from .base import DEFAULT_RUDDER_LIMIT_RAD, HeadingFeedback, as_gain_row, check_period, clip
from .observer import DERIVATIVES, RUDDER_SIGNALS, ResidualDisturbance, WaveObserver, measured_acceleration

MODES: tuple[str, ...] = ("observer", "oracle")
COMPENSATIONS: tuple[str, ...] = ("none", "receding")
#: Compensation used when none is asked for (see the module docstring for why).
DEFAULT_COMPENSATION = "none"


def select_order(J: list[float], eps: float, max_iterations: int) -> tuple[int, str | None]:
    """Order N of the law (27) from J_approx^(1..n), Remark 3 with a safeguard.

    Returns (N, event): the first k >= 2 with |J_{k-1} - J_k| / J_k < eps and event None;
    otherwise the k with the smallest J among those before the first non-finite or growing
    J, with event ``"diverged"`` (J_k not finite), ``"grew"`` (J_k > J_{k-1}) or
    ``"not_converged"`` (``max_iterations`` reached).  If fewer than ``max_iterations``
    values are given and none of these happened, the event is ``"undecided"`` (ask for
    more iterations).  ``max_iterations == 1`` gives (1, None).
    """
    if max_iterations <= 1:
        return 1, None
    best = 1
    for k in range(2, len(J) + 1):
        Jp, Jk = J[k - 2], J[k - 1]
        if not math.isfinite(Jk):
            return best, "diverged"
        if Jk > Jp:
            return best, "grew"
        best = k
        if Jk <= 1e-300 or abs(Jp - Jk) / Jk < eps:
            return k, None
    return best, ("not_converged" if len(J) >= max_iterations else "undecided")


@dataclass
class ReplanStats:
    """Counters of the receding-horizon compensation.

    Attributes
    ----------
    replans : int
    diverged, grew, not_converged : int
        Safeguard events by kind (see :func:`select_order`).
    order_counts : dict
        N used -> number of replans.
    wall_s_total, wall_s_max : float
        Wall time of the successive approximations (s).
    last_J : list of float
        J_approx of the last replan.
    """

    replans: int = 0
    diverged: int = 0
    grew: int = 0
    not_converged: int = 0
    order_counts: dict = field(default_factory=dict)
    wall_s_total: float = 0.0
    wall_s_max: float = 0.0
    last_J: list = field(default_factory=list)

    @property
    def safeguard_events(self) -> int:
        """Replans where the safeguard, not Remark 3, chose N."""
        return self.diverged + self.grew + self.not_converged

    @property
    def wall_s_mean(self) -> float:
        return self.wall_s_total / self.replans if self.replans else 0.0


class OdrcController(HeadingFeedback):
    """ODRC heading controller u = -R^-1 B^T [P x + P_bar w_hat + g] (29).

    Parameters
    ----------
    design : OdrcDesign
        K = R^-1 B^T P, Kw = R^-1 B^T P_bar, the exosystem (F, H), observer gain L, model.
    reference : float, list of (t_s, psi_rad) or callable
        Heading reference psi_ref(t) (rad).
    dt : float
        Control period (s): the observer's discretisation step.
    mode : {"observer", "oracle"}
    wave_state : callable () -> (2N,) array
        The true exosystem state w now (the plant's ``wave_state()``); required by the
        oracle, ignored by the observer.
    compensation : {"none", "receding"}
    replan_s, horizon_s, plan_dt_s : float
        Replanning period, horizon and grid step of the successive approximation (s).
    eps : float
        Precision of Remark 3 (relative change of J_approx).
    max_iterations : int
        Largest k tried per replan.
    derivative : {"difference", "auto", "measured"}
        Source of (v', r') for the d reconstruction (:mod:`odrc.controllers.observer`):
        "difference" (default) the difference quotient of the measured v and r only;
        "measured" the measurement's ``v_dot``, ``r_dot`` (a plant that hands out its exact
        accelerations makes the reconstruction exact, which flatters the observer); "auto"
        those when present, else the difference.
    rudder_signal : {"continuous", "held"}
        How the actual rudder angle moves between samples, for the reconstruction:
        continuously (servo; trapezoid of the samples) or held (ideal ZOH actuator).
    rudder_limit_rad : float
        |command| limit (rad), default 35 deg; also the anti-windup threshold.

    Attributes
    ----------
    w_hat : (2N,) the wave state used by the last update
    d_hat : float, the last reconstructed d (observer mode; nan before the second update)
    x : (4,) the state used by the last update
    plan_stats : ReplanStats
    """

    def __init__(self, design: OdrcDesign, reference: Any = 0.0, *, dt: float, mode: str = "observer",
                 wave_state: Callable[[], np.ndarray] | None = None,
                 compensation: str = DEFAULT_COMPENSATION, replan_s: float = 1.0, horizon_s: float = 20.0,
                 plan_dt_s: float = 0.05, eps: float = 0.05, max_iterations: int = 6,
                 derivative: str = "difference", rudder_signal: str = "continuous", rudder_limit_rad: float = DEFAULT_RUDDER_LIMIT_RAD,
                 name: str | None = None) -> None:
        if mode not in MODES:
            raise ConfigError(f"odrc.mode = {mode!r}: expected one of {', '.join(MODES)}")
        if compensation not in COMPENSATIONS:
            raise ConfigError(f"odrc.compensation = {compensation!r}: expected one of {', '.join(COMPENSATIONS)}")
        if derivative not in DERIVATIVES:
            raise ConfigError(f"odrc.derivative = {derivative!r}: expected one of {', '.join(DERIVATIVES)}")
        if rudder_signal not in RUDDER_SIGNALS:
            raise ConfigError(f"odrc.rudder_signal = {rudder_signal!r}: expected one of {', '.join(RUDDER_SIGNALS)}")
        if mode == "oracle" and not callable(wave_state):
            raise ConfigError(f"odrc.wave_state = {wave_state!r}: expected a callable () -> w for mode 'oracle'")
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
            raise ConfigError(f"odrc.max_iterations = {max_iterations!r}: expected an integer >= 1")
        self.design = design
        self._init_heading(reference, rudder_limit_rad)
        self.dt = check_period("odrc.dt", dt)
        self.mode = mode
        self.wave_state = wave_state
        self.compensation = compensation
        self.replan_s = check_period("odrc.replan_s", replan_s)
        self.plan_dt_s = check_period("odrc.plan_dt_s", plan_dt_s)
        self.horizon_s = check_range("odrc.horizon_s", horizon_s, 10 * self.plan_dt_s, None)
        self.eps = check_range("odrc.eps", eps, 0.0, None, low_open=True)
        self.max_iterations = int(max_iterations)
        self.derivative = derivative
        self.rudder_signal = rudder_signal
        self.name = name or ("odrc" if mode == "observer" else "odrc-oracle")
        self.K = as_gain_row("design.K", design.K, 4)
        self.nw = design.F.shape[0]
        self.Kw = as_gain_row("design.Kw", design.Kw, self.nw)
        self._BtR = np.linalg.solve(design.R, design.model.B.reshape(1, -1))[0]  # R^-1 B^T
        self._residual = ResidualDisturbance(design.model)
        self._observer = WaveObserver(design.F, design.H, design.L, self.dt)
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        self._observer.reset()
        self._prev: tuple[float, float, float] | None = None   # (v, r, rudder) at the last update
        self._prev_d: float | None = None                      # d at the last update (measured accel.)
        self.w_hat = np.zeros(self.nw)
        self.d_hat = float("nan")
        self.x = np.zeros(4)
        self.plan_stats = ReplanStats()
        self._plan_t: float | None = None
        self._plan_grid = np.zeros(1)
        self._plan_gB = np.zeros(1)

    # -- wave state ---------------------------------------------------------------------------
    def _oracle(self) -> np.ndarray:
        w = np.asarray(self.wave_state(), dtype=float).reshape(-1)  # type: ignore[misc]
        if w.shape != (self.nw,):
            raise ConfigError(f"odrc.wave_state(): expected shape ({self.nw},), got {w.shape}")
        return w

    def _observe(self, h: float | None, meas: Any) -> np.ndarray:
        s1 = (float(meas.v), float(meas.r), float(meas.rudder))
        acc = None if self.derivative == "difference" else measured_acceleration(meas)
        if self.derivative == "measured" and acc is None:
            raise ConfigError(f"{self.name}.derivative = 'measured': meas has no v_dot and r_dot")
        d1 = None if acc is None else self._residual.at_sample(acc[0], acc[1], *s1)
        if h is not None and h > 0.0 and self._prev is not None:
            if d1 is not None and self._prev_d is not None:
                d_bar = 0.5 * (d1 + self._prev_d)
            else:
                d_bar = self._residual.over_interval(h, self._prev, s1, self.rudder_signal == "held")
            self._observer.step(d_bar, h)
            self.d_hat = d_bar if d1 is None else d1
        self._prev, self._prev_d = s1, d1
        return self._observer.w_hat.copy()

    # -- compensation -------------------------------------------------------------------------
    def _g_term(self, t: float) -> float:
        """R^-1 B^T g(t - t_plan) of the current plan (0 outside it)."""
        if self._plan_t is None:
            return 0.0
        return float(np.interp(t - self._plan_t, self._plan_grid, self._plan_gB, left=0.0, right=0.0))

    def _replan(self, t: float, x: np.ndarray, w: np.ndarray) -> None:
        st = self.plan_stats
        start = time.perf_counter()
        res = successive_approximation(self.design, x, w, self.horizon_s, self.plan_dt_s,
                                       min(2, self.max_iterations))
        N, event = select_order(res.J_approx, self.eps, self.max_iterations)
        if event == "undecided":
            res = successive_approximation(self.design, x, w, self.horizon_s, self.plan_dt_s, self.max_iterations)
            N, event = select_order(res.J_approx, self.eps, self.max_iterations)
        wall = time.perf_counter() - start
        st.replans += 1
        st.wall_s_total += wall
        st.wall_s_max = max(st.wall_s_max, wall)
        st.last_J = list(res.J_approx)
        st.order_counts[N] = st.order_counts.get(N, 0) + 1
        if event in ("diverged", "grew", "not_converged"):
            setattr(st, event, getattr(st, event) + 1)
        self._plan_t = t
        self._plan_grid = res.t
        self._plan_gB = np.zeros(res.t.size) if N == 1 else res.g[N - 1] @ self._BtR

    # -- law ------------------------------------------------------------------------------------
    def update(self, t: float, meas: Any) -> float:
        t, h, e = self._tick(t, meas)
        w = self._oracle() if self.mode == "oracle" else self._observe(h, meas)
        x = np.array([float(meas.v), float(meas.r), e, 0.0])
        u_rest = -float(self.K[:3] @ x[:3]) - float(self.Kw @ w)
        x[3] = self._integrator.update(t, e, u_rest - self._g_term(t), -float(self.K[3]), self.rudder_limit_rad)
        if self.compensation == "receding" and (self._plan_t is None or t - self._plan_t >= self.replan_s - 1e-9):
            self._replan(t, x, w)
        self.w_hat, self.x = w, x
        return clip(u_rest - self._g_term(t) - float(self.K[3]) * x[3], self.rudder_limit_rad)
