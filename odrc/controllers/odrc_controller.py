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

* ``"newton"``: receding-horizon ODRC with the convergent solver of (18)
  (:func:`odrc.compensation.solve_compensation`, ``method="newton"``).  Every ``replan_s``
  (at the first control step at or after it) the Bolza cost C of the law (27) over
  ``horizon_s`` -- the index (16) on the horizon plus the k = 1 law's cost-to-go
  x^T P x + 2 x^T P_bar w at its end -- is minimised over nu = R^-1 B^T g from the current
  (x, w_hat) (observer) or (x, w) (oracle), on the model (7) with the exosystem (12)
  predicting w.  The start is the previous plan shifted in time (0 beyond its horizon);
  nu(t - t_plan) is applied until the next replan.  The rudder limit enters the
  optimisation as the solver's exterior penalty rho int max(0, |u| - u_max)^2 dt
  (``rudder_penalty`` = rho), so a plan stays within the limit to a margin of order 1/rho
  instead of relying on the clip alone; the clip stays as the last guard.  If the model's
  closed loop diverges from the warm start, the replan restarts from g = 0, and if it
  diverges from there too, g = 0 (the k = 1 law) is applied until the next replan (a
  *fallback*, counted in :class:`ReplanStats`, the only safeguard event of this method).

Default ``"none"`` (:data:`DEFAULT_COMPENSATION`), on evidence, not cost.  ``"receding"``
buys nothing: in the paper setup (printed model, signed reading, H = [12.06, 16.01])
J_approx grows at k = 2 in every replan, so the safeguard keeps g = 0 and the commands equal
the uncompensated law's (a replan of 20 s on 0.05 s costs 1-2 ms median).  ``"newton"`` wins
on index J where the model fits (paper: J 32 % lower with the oracle, 30 % with the observer,
same seed), but it trades heading error for rudder and the integral, as J asks, so the rms
heading error is 5-15 % higher on every scenario tried, and on ``rough`` with the oracle J is
3 % higher; the default therefore stays the k = 1 law, and receding-horizon ODRC is
``odrc-rh`` / ``odrc-rh-oracle`` (numbers and commands: docs/controllers.md).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..approx import successive_approximation
from ..compensation import solve_compensation
from ..design import OdrcDesign
from ..errors import ConfigError, check_range
from .base import DEFAULT_RUDDER_LIMIT_RAD, HeadingFeedback, as_gain_row, check_period, clip
from .observer import DERIVATIVES, RUDDER_SIGNALS, ResidualDisturbance, WaveObserver, measured_acceleration

MODES: tuple[str, ...] = ("observer", "oracle")
COMPENSATIONS: tuple[str, ...] = ("none", "receding", "newton")
#: Compensation used when none is asked for (see the module docstring for why).
DEFAULT_COMPENSATION = "none"
#: Defaults of the convergent receding-horizon compensation (``compensation="newton"``):
#: replanning period, horizon and grid step (s), and the largest number of laws per replan.
RH_REPLAN_S = 0.5
RH_HORIZON_S = 20.0
RH_PLAN_DT_S = 0.1
RH_MAX_ITERATIONS = 8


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
    method : {"receding", "newton", "none"}
        The controller's ``compensation``.
    replans : int
    diverged, grew, not_converged : int
        Safeguard events by kind (see :func:`select_order`), ``compensation="receding"``;
        with ``"newton"``, ``not_converged`` counts replans stopped at ``max_iterations``
        (their last iterate is still used: it never costs more than the warm start).
    fallbacks : int
        ``"newton"``: replans whose closed loop diverged from the warm start *and* from g = 0,
        so g = 0 (the k = 1 law) was applied until the next replan.
    cold_restarts : int
        ``"newton"``: replans whose warm start diverged and which restarted from g = 0.
    iterations_total : int
        ``"newton"``: Newton steps taken, summed over replans.
    cost_start_total, cost_end_total : float
        ``"newton"``: Bolza cost C (*) of :mod:`odrc.compensation` (rudder penalty included)
        of the warm start and of the applied plan, summed over replans.
    prediction_sq_total : (4,) array
        ``"newton"``: sum over replans of (x - x_plan)^2, x the state at a replan and x_plan
        what the previous plan predicted for that moment (model (7) and exosystem (12));
        ``prediction_count`` replans contributed.  Its root mean is the model's one-period
        prediction error as the controller saw it.
    wall_s_total, wall_s_max : float
        Wall time of the solves (s).
    wall_s : list of float
        Wall time of every replan (s), for percentiles.
    last_J : list of float
        J_approx (``"receding"``) or J_k (``"newton"``) of the last replan.
    """

    method: str = "receding"
    replans: int = 0
    diverged: int = 0
    grew: int = 0
    not_converged: int = 0
    fallbacks: int = 0
    cold_restarts: int = 0
    iterations_total: int = 0
    cost_start_total: float = 0.0
    cost_end_total: float = 0.0
    prediction_sq_total: np.ndarray = field(default_factory=lambda: np.zeros(4))
    prediction_count: int = 0
    order_counts: dict = field(default_factory=dict)
    wall_s_total: float = 0.0
    wall_s_max: float = 0.0
    wall_s: list = field(default_factory=list)
    last_J: list = field(default_factory=list)

    @property
    def safeguard_events(self) -> int:
        """Replans where a safeguard, not the method, chose the plan."""
        if self.method == "newton":
            return self.fallbacks
        return self.diverged + self.grew + self.not_converged

    @property
    def wall_s_mean(self) -> float:
        return self.wall_s_total / self.replans if self.replans else 0.0

    @property
    def wall_s_p99(self) -> float:
        return float(np.percentile(self.wall_s, 99)) if self.wall_s else 0.0

    @property
    def iterations_mean(self) -> float:
        return self.iterations_total / self.replans if self.replans else 0.0

    @property
    def prediction_rms(self) -> np.ndarray:
        """RMS one-period prediction error of [v, r, psi_e, psi_I] (SI, rad)."""
        return np.sqrt(self.prediction_sq_total / max(self.prediction_count, 1))

    def record_wall(self, wall: float) -> None:
        self.replans += 1
        self.wall_s_total += wall
        self.wall_s_max = max(self.wall_s_max, wall)
        self.wall_s.append(wall)

    def metrics(self) -> dict[str, float]:
        """Entries for ``metrics.json`` (``controller_`` prefixed)."""
        out: dict[str, float] = {"replans": self.replans, "safeguard_events": self.safeguard_events,
                                 "wall_s_mean": self.wall_s_mean, "wall_s_p99": self.wall_s_p99,
                                 "wall_s_max": self.wall_s_max}
        if self.method == "newton":
            n = max(self.replans, 1)
            out.update(fallbacks=self.fallbacks, cold_restarts=self.cold_restarts,
                       not_converged=self.not_converged, iterations_mean=self.iterations_mean,
                       plan_cost_start_mean=self.cost_start_total / n, plan_cost_mean=self.cost_end_total / n,
                       **{f"prediction_rms_{k}": float(e) for k, e in zip(("v", "r", "psi_e", "psi_i"),
                                                                            self.prediction_rms)})
        return {f"controller_{k}": v for k, v in out.items()}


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
    compensation : {"none", "receding", "newton"}
        g = 0 (the k = 1 law), the paper's successive approximation, or the convergent
        receding-horizon compensation (module docstring).
    replan_s, horizon_s, plan_dt_s : float, optional
        Replanning period, horizon and grid step of the plan (s); defaults 1, 20, 0.05 for
        ``"receding"`` and :data:`RH_REPLAN_S`, :data:`RH_HORIZON_S`, :data:`RH_PLAN_DT_S`
        for ``"newton"``.
    eps : float
        Precision of Remark 3 (relative change of J_approx), ``"receding"`` only.
    max_iterations : int, optional
        Largest k tried per replan (``"newton"``: laws k = 1..N, the warm start being k = 1);
        default 6, or :data:`RH_MAX_ITERATIONS` for ``"newton"``.
    rudder_penalty : float
        ``"newton"``: rho of the exterior penalty rho int max(0, |u| - limit)^2 dt that keeps
        the plan inside the rudder limit (:mod:`odrc.compensation`), per rad^2 s.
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
    d_hat : float (or p values for a design with a disturbance vector, ``design.D``), the last
        reconstructed d (observer mode; nan before the second update)
    x : (4,) the state used by the last update
    plan_stats : ReplanStats
    last_plan : CompensationResult or None
        ``"newton"``: the solve of the last replan (None before it, or after a fallback).
    """

    def __init__(self, design: OdrcDesign, reference: Any = 0.0, *, dt: float, mode: str = "observer",
                 wave_state: Callable[[], np.ndarray] | None = None,
                 compensation: str = DEFAULT_COMPENSATION, replan_s: float | None = None,
                 horizon_s: float | None = None, plan_dt_s: float | None = None, eps: float = 0.05,
                 max_iterations: int | None = None, rudder_penalty: float = 1e4,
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
        rh = compensation == "newton"
        if max_iterations is None:
            max_iterations = RH_MAX_ITERATIONS if rh else 6
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
            raise ConfigError(f"odrc.max_iterations = {max_iterations!r}: expected an integer >= 1")
        self.design = design
        self._init_heading(reference, rudder_limit_rad)
        self.dt = check_period("odrc.dt", dt)
        self.mode = mode
        self.wave_state = wave_state
        self.compensation = compensation
        self.replan_s = check_period("odrc.replan_s", (RH_REPLAN_S if rh else 1.0) if replan_s is None else replan_s)
        self.plan_dt_s = check_period("odrc.plan_dt_s",
                                      (RH_PLAN_DT_S if rh else 0.05) if plan_dt_s is None else plan_dt_s)
        self.horizon_s = check_range("odrc.horizon_s", (RH_HORIZON_S if rh else 20.0) if horizon_s is None
                                     else horizon_s, 10 * self.plan_dt_s, None)
        self.rudder_penalty = check_range("odrc.rudder_penalty", rudder_penalty, 0.0, None, low_open=True)
        self.eps = check_range("odrc.eps", eps, 0.0, None, low_open=True)
        self.max_iterations = int(max_iterations)
        self.derivative = derivative
        self.rudder_signal = rudder_signal
        self.name = name or ("odrc" if mode == "observer" else "odrc-oracle")
        self.K = as_gain_row("design.K", design.K, 4)
        self.nw = design.F.shape[0]
        self.Kw = as_gain_row("design.Kw", design.Kw, self.nw)
        self._BtR = np.linalg.solve(design.R, design.model.B.reshape(1, -1))[0]  # R^-1 B^T
        self._residual = ResidualDisturbance(design.model, design.D)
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
        self.plan_stats = ReplanStats(method=self.compensation)
        self.last_plan: Any = None      # CompensationResult of the last "newton" replan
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

    def metrics(self) -> dict[str, float]:
        """All replan statistics as ``metrics.json`` entries (empty for the k = 1 law)."""
        return {} if self.compensation == "none" else self.plan_stats.metrics()

    def _warm_start(self, t: float, grid: np.ndarray) -> np.ndarray | None:
        """The previous plan shifted in time onto ``grid`` (0 beyond its horizon); None at first."""
        if self._plan_t is None:
            return None
        return np.interp(grid + (t - self._plan_t), self._plan_grid, self._plan_gB, right=0.0)

    def _replan_newton(self, t: float, x: np.ndarray, w: np.ndarray) -> None:
        """One replan of the convergent compensation: (18) from (x, w) by Newton, warm started."""
        st = self.plan_stats
        start = time.perf_counter()
        if self.last_plan is not None:
            # what the last plan predicted for now, against what the measurement says
            tp = self.last_plan.t
            pred = np.array([np.interp(t - self._plan_t, tp, self.last_plan.x[-1][:, i]) for i in range(4)])
            st.prediction_sq_total += (x - pred) ** 2
            st.prediction_count += 1
        n = int(round(self.horizon_s / self.plan_dt_s))
        grid = np.linspace(0.0, self.horizon_s, n + 1)
        nu0 = self._warm_start(t, grid)
        limit = self.rudder_limit_rad if math.isfinite(self.rudder_limit_rad) else None
        kw = dict(method="newton", max_iterations=self.max_iterations, rudder_limit_rad=limit,
                  rudder_penalty=self.rudder_penalty)
        res = solve_compensation(self.design, x, w, self.horizon_s, self.plan_dt_s, nu0=nu0, **kw)
        if res.diverged_at is not None and nu0 is not None:
            st.cold_restarts += 1
            res = solve_compensation(self.design, x, w, self.horizon_s, self.plan_dt_s, **kw)
        if res.diverged_at is not None:
            # the model's closed loop escapes from here whatever g: keep the k = 1 law
            st.fallbacks += 1
            nu = np.zeros(grid.size)
            st.last_J = []
        else:
            nu = res.nu[-1]
            st.iterations_total += len(res.C) - 1
            st.cost_start_total += res.C[0]
            st.cost_end_total += res.C[-1]
            st.not_converged += not res.converged
            st.last_J = list(res.J)
        st.record_wall(time.perf_counter() - start)
        self.last_plan = None if res.diverged_at is not None else res
        self._plan_t, self._plan_grid, self._plan_gB = t, grid, nu

    def _replan(self, t: float, x: np.ndarray, w: np.ndarray) -> None:
        if self.compensation == "newton":
            self._replan_newton(t, x, w)
            return
        st = self.plan_stats
        start = time.perf_counter()
        res = successive_approximation(self.design, x, w, self.horizon_s, self.plan_dt_s,
                                       min(2, self.max_iterations))
        N, event = select_order(res.J_approx, self.eps, self.max_iterations)
        if event == "undecided":
            res = successive_approximation(self.design, x, w, self.horizon_s, self.plan_dt_s, self.max_iterations)
            N, event = select_order(res.J_approx, self.eps, self.max_iterations)
        st.record_wall(time.perf_counter() - start)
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
        if self.compensation != "none" and (self._plan_t is None or t - self._plan_t >= self.replan_s - 1e-9):
            self._replan(t, x, w)
        self.w_hat, self.x = w, x
        return clip(u_rest - self._g_term(t) - float(self.K[3]) * x[3], self.rudder_limit_rad)
