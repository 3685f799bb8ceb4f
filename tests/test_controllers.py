"""Tests of odrc.controllers against a plain-numpy plant of eq. (7).

The plant here is independent of the controllers: rows 1-2 of (7) with the signed reading of
the printed model (30), written out inline, integrated by classical RK4 at 0.01 s with the
rudder command held over each 0.05 s control period (ideal rudder, no rate limit).  The
measurement is a small dataclass with the plant's field names; heading is wrapped to
(-pi, pi] as the plant may deliver it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.optimize

from odrc.controllers import (Controller, HeadingIntegrator, HeadingReference, LqrController, OdrcController,
                              ResidualDisturbance, RudderStep, WaveObserver, ZigZag, make_controller, nomoto_first_order,
                              pid_gains, reduced_gain, select_order, ssa)
from odrc.design import design_odrc
from odrc.errors import ConfigError
from odrc.model import printed_model
from odrc.waves import exosystem, exosystem_state

FREQS = np.array([0.6320, 1.0470])
GAINS = np.array([12.0638, 16.0068])
PHASES = np.array([0.3, 1.7])
DT = 0.05
INF = math.inf  # the paper's setup has no rudder limit


@pytest.fixture(scope="module")
def design():
    model = printed_model("signed")
    F, H = exosystem(FREQS, GAINS)
    return design_odrc(model, np.eye(4), 5.0, F, H)


@dataclass
class Meas:
    """The plant's measurement, as far as the controllers read it (SI, rad)."""

    t: float
    psi: float
    r: float
    v: float
    u: float
    rudder: float
    wave_d: float


@dataclass
class Run:
    t: np.ndarray
    v: np.ndarray
    r: np.ndarray
    psi: np.ndarray         # unwrapped plant heading
    rudder: np.ndarray
    d: np.ndarray
    w_err: np.ndarray       # |w_hat - w| when the controller has w_hat, else nan
    controller: object

    def psi_e(self, psi_ref) -> np.ndarray:
        return np.array([ssa(psi_ref(t) - p) for t, p in zip(self.t, self.psi)])


_CLOCK = [0.0]   # simulation time of the running closed loop


def _true_wave_state() -> np.ndarray:
    """The plant's wave_state(): the true exosystem state w at the current simulation time."""
    return exosystem_state(_CLOCK[0], FREQS, PHASES)


def simulate(design, make, T, *, wave_scale=1.0, d_const=0.0, psi0=0.0, substeps=5) -> Run:
    """Closed loop of the test plant with ``make(wave_state) -> controller``."""
    m = design.model
    (a11, a12), (a21, a22) = m.A[:2, :2]
    b1, b2 = m.B[:2]
    d1, d2 = m.D[:2]
    G = np.array(m.G)
    gains = GAINS * wave_scale

    def dist(t):
        return float(gains @ np.cos(FREQS * t + PHASES)) + d_const

    def rhs(t, s, delta):
        v, r = s[0], s[1]
        phi = np.array([v * abs(v), r * abs(r), v * abs(r), abs(v) * r])  # signed reading of f
        d = dist(t)
        return np.array([a11 * v + a12 * r + b1 * delta + d1 * d + G[0] @ phi,
                         a21 * v + a22 * r + b2 * delta + d2 * d + G[1] @ phi,
                         r])

    clock = _CLOCK
    clock[0] = 0.0
    ctrl = make(_true_wave_state)
    n = int(round(T / DT))
    h = DT / substeps
    s = np.array([0.0, 0.0, psi0])
    rudder = 0.0
    out = {k: np.zeros(n) for k in ("t", "v", "r", "psi", "rudder", "d", "w_err")}
    for i in range(n):
        t = i * DT
        clock[0] = t
        meas = Meas(t, ssa(s[2]), s[1], s[0], m.speed_m_s, rudder, dist(t))
        rudder = ctrl.update(t, meas)
        w_hat = getattr(ctrl, "w_hat", None)
        out["w_err"][i] = np.linalg.norm(w_hat - exosystem_state(t, FREQS, PHASES) * wave_scale) \
            if w_hat is not None and w_hat.size else np.nan
        for key, val in (("t", t), ("v", s[0]), ("r", s[1]), ("psi", s[2]), ("rudder", rudder), ("d", meas.wave_d)):
            out[key][i] = val
        for j in range(substeps):
            tt = t + j * h
            k1 = rhs(tt, s, rudder)
            k2 = rhs(tt + h / 2, s + h / 2 * k1, rudder)
            k3 = rhs(tt + h / 2, s + h / 2 * k2, rudder)
            k4 = rhs(tt + h, s + h * k3, rudder)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Run(controller=ctrl, **out)


def rms(a) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


# --- angles and references ---------------------------------------------------------------

def test_ssa_properties():
    for a in np.linspace(-10, 10, 201):
        b = ssa(a)
        assert -math.pi < b <= math.pi
        assert math.isclose(math.cos(a), math.cos(b), abs_tol=1e-12)
        assert math.isclose(math.sin(a), math.sin(b), abs_tol=1e-12)
    assert ssa(math.pi) == math.pi and ssa(-math.pi) == math.pi
    assert ssa(math.radians(179) - math.radians(-179)) == pytest.approx(math.radians(-2))


def test_reference_schedule():
    ref = HeadingReference([(0.0, 0.1), (10.0, 0.5), (20.0, -0.2)])
    assert [ref(t) for t in (-1.0, 0.0, 9.99, 10.0, 15.0, 25.0)] == [0.1, 0.1, 0.1, 0.5, 0.5, -0.2]
    assert HeadingReference.constant(0.3)(1e6) == 0.3
    # a clock that sums 4 ms steps reads 9.99999999999 s at 10 s: the step is taken on time
    clock = sum([0.004] * 2500)
    assert clock < 10.0 and ref(clock) == 0.5
    assert ref(10.0 - 1e-6) == 0.1          # a microsecond early is before the step
    for bad in ([], [(1.0, 0.0), (0.0, 1.0)], [(0.0, math.nan)], "north"):
        with pytest.raises(ConfigError):
            HeadingReference(bad)


def test_heading_error_uses_smallest_angle(design):
    ctrl = LqrController(design, math.radians(179), integral=False, rudder_limit_rad=INF)
    ctrl.update(0.0, Meas(0.0, math.radians(-179), 0.0, 0.0, 2.0, 0.0, 0.0))
    assert ctrl.x[2] == pytest.approx(math.radians(-2))


def test_wraparound_closed_loop(design):
    """Reference 179 deg, start at -179 deg: the loop turns 2 deg the short way across +-pi."""
    psi_ref = math.radians(179)
    for name in ("lqr", "pid", "odrc"):
        run = simulate(design, lambda ws: make_controller(name, design, dt=DT, reference=psi_ref),
                       60.0, wave_scale=0.0, psi0=math.radians(-179))
        e = run.psi_e(lambda t: psi_ref)
        assert np.max(np.abs(e)) <= math.radians(2) * 1.3, name   # no turn the long way round
        assert abs(e[-1]) < math.radians(0.1), name
        assert abs(run.psi[-1] - run.psi[0]) < math.radians(3), name


# --- the paper's setup -----------------------------------------------------------------

@pytest.fixture(scope="module")
def paper_runs(design):
    """LQR, ODRC oracle and ODRC observer in the paper setup, no rudder limit, 130 s."""
    runs = {}
    for name in ("lqr", "odrc-oracle", "odrc"):
        runs[name] = simulate(design, lambda ws: make_controller(name, design, dt=DT, reference=0.0,
                                                                 wave_state=ws, rudder_limit_rad=INF), 130.0)
    return runs


def test_odrc_beats_lqr_on_heading_error(paper_runs):
    """rms psi_e over 100 s: oracle from t = 0, observer after its 30 s convergence window."""
    e = {k: r.psi_e(lambda t: 0.0) for k, r in paper_runs.items()}
    n100, n30 = int(100 / DT), int(30 / DT)
    lqr_full, lqr_late = rms(e["lqr"][:n100]), rms(e["lqr"][n30:])
    oracle_full, obs_full, obs_late = rms(e["odrc-oracle"][:n100]), rms(e["odrc"][:n100]), rms(e["odrc"][n30:])
    print(f"\nrms psi_e (rad) 0-100 s: lqr {lqr_full:.4f} odrc-oracle {oracle_full:.4f} odrc {obs_full:.4f}; "
          f"30-130 s: lqr {lqr_late:.4f} odrc {obs_late:.4f}")
    assert oracle_full < 0.99 * lqr_full
    assert obs_late < 0.99 * lqr_late


def test_odrc_lowers_the_index(paper_runs, design):
    """The average index (16) (over v, r, psi_e, u; psi_I left out) is what ODRC minimises."""
    J = {}
    for k, r in paper_runs.items():
        n30 = int(30 / DT)
        x = np.stack([r.v, r.r, r.psi_e(lambda t: 0.0)], axis=1)[n30:]
        J[k] = float(np.mean(np.sum(x**2, axis=1) + design.R[0, 0] * r.rudder[n30:] ** 2))
    print(f"\nJ (30-130 s): {J}")
    assert J["odrc-oracle"] < 0.5 * J["lqr"] and J["odrc"] < 0.5 * J["lqr"]


def test_observer_converges(paper_runs):
    run = paper_runs["odrc"]
    err0 = run.w_err[1]
    late = np.max(run.w_err[int(25 / DT):int(30 / DT)])
    print(f"\n|w_hat - w|: {err0:.3f} at t = 0.05 s, max {late:.4f} over 25-30 s")
    assert late < 0.1 * err0
    # d reconstruction: the interval mean of d, so compare with the mid-interval true d.
    ctrl = run.controller
    assert isinstance(ctrl, OdrcController) and math.isfinite(ctrl.d_hat)


def test_wave_observer_step_is_exact_for_held_input(design):
    """ZOH step against an independent solve_ivp integration of (28)."""
    obs = WaveObserver(design.F, design.H, design.L, DT)
    w0 = np.array([0.3, -0.2, 0.1, 0.5])
    obs.reset(w0)
    d = 7.5
    for h in (DT, 0.013):
        obs.reset(w0)
        got = obs.step(d, h)
        Ao = design.F - design.L @ design.H
        ref = scipy.integrate.solve_ivp(lambda t, w: Ao @ w + design.L[:, 0] * d, (0, h), w0,
                                        rtol=1e-12, atol=1e-14).y[:, -1]
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-11)


def test_disturbance_reconstruction_in_closed_loop(design):
    """d_hat against the interval mean of the true d, closed loop in the paper setup.

    The test plant's rudder is an ideal ZOH (it jumps at the samples): with
    rudder_signal="held" the reconstruction is exact to O(h^2); the default trapezoid (meant
    for a servo rudder) is off by D2^T B2 (jump) / (2 |D2|^2), here under 1 % of |d|."""
    errs = {}
    for signal in ("held", "continuous"):
        ctrl = OdrcController(design, 0.0, dt=DT, rudder_limit_rad=INF, rudder_signal=signal)
        rec = simulate(design, lambda ws: _Recorder(ctrl), 20.0).controller
        t0 = np.array(rec.t[1:]) - DT
        d_mean = np.array([scipy.integrate.quad(lambda t: float(GAINS @ np.cos(FREQS * t + PHASES)), a, a + DT)[0]
                           for a in t0]) / DT
        errs[signal] = np.abs(np.array(rec.d[1:]) - d_mean) / np.max(np.abs(d_mean))
    print(f"\nd reconstruction, max error / max |d| after 1 s: held {np.max(errs['held'][20:]):.1e}, "
          f"continuous {np.max(errs['continuous'][20:]):.1e}")
    assert np.max(errs["held"]) < 1e-3
    assert np.max(errs["continuous"][int(1.0 / DT):]) < 0.01


@pytest.mark.parametrize("derivative", ["difference", "measured"])
def test_residual_disturbance_second_order(design, derivative):
    """Smooth rudder and waves on an accurate solve_ivp trajectory of (7): the reconstruction
    from the interval end samples is the interval mean of d with an O(h^2) error."""
    m = design.model
    rud = lambda t: 0.1 * np.sin(0.5 * t)
    dist = lambda t: float(GAINS @ np.cos(FREQS * t + PHASES))

    def rhs(t, x2):
        return np.array(m.sway_yaw_acceleration(x2[0], x2[1], rud(t), dist(t)))
    res = ResidualDisturbance(m)
    errs = []
    for h in (0.05, 0.025):
        t = np.arange(0.0, 10.0 + h / 2, h)
        sol = scipy.integrate.solve_ivp(rhs, (0, 10.0), [0.05, -0.02], t_eval=t, rtol=1e-11, atol=1e-13)
        x = sol.y.T
        samples = [(x[i, 0], x[i, 1], rud(ti)) for i, ti in enumerate(t)]
        if derivative == "difference":
            d_hat = np.array([res.over_interval(h, samples[i], samples[i + 1]) for i in range(t.size - 1)])
        else:
            acc = np.array([rhs(ti, x[i]) for i, ti in enumerate(t)])
            d_s = np.array([res.at_sample(acc[i, 0], acc[i, 1], *samples[i]) for i in range(t.size)])
            np.testing.assert_allclose(d_s, [dist(ti) for ti in t], atol=1e-6)   # exact at a sample
            d_hat = 0.5 * (d_s[1:] + d_s[:-1])
        d_mean = np.array([scipy.integrate.quad(dist, t[i], t[i + 1])[0] / h for i in range(t.size - 1)])
        errs.append(np.max(np.abs(d_hat - d_mean)))
    assert errs[0] < 1e-3 * max(abs(dist(ti)) for ti in np.linspace(0, 10, 50)) * 28
    assert 3.0 < errs[0] / errs[1] < 5.0, errs      # second order in h


class _Recorder:
    """Wraps an OdrcController and records d_hat."""

    def __init__(self, inner):
        self.inner, self.name, self.t, self.d = inner, inner.name, [], []

    def reset(self):
        self.inner.reset()

    def update(self, t, meas):
        u = self.inner.update(t, meas)
        self.t.append(t)
        self.d.append(self.inner.d_hat)
        return u


# --- integral action ----------------------------------------------------------------------

def test_integral_removes_constant_offset(design):
    d_c = 3.0   # constant disturbance in (7): yaw acceleration D2[1] d_c = 0.082 rad/s^2
    with_i = simulate(design, lambda ws: make_controller("lqr", design, dt=DT, reference=0.0), 120.0,
                      wave_scale=0.0, d_const=d_c)
    without = simulate(design, lambda ws: make_controller("lqr", design, dt=DT, reference=0.0, integral=False),
                       120.0, wave_scale=0.0, d_const=d_c)
    e_i, e_n = with_i.psi_e(lambda t: 0.0), without.psi_e(lambda t: 0.0)
    # Independent prediction of the offset without integral: equilibrium of the 3-state loop
    # A3 x - B3 K3 x + D3 d + f(x) = 0, from the linear solution by Newton (fsolve).
    m = design.model
    K3 = reduced_gain(design)
    A3 = m.A[:3, :3] - np.outer(m.B[:3], K3)
    x_lin = -np.linalg.solve(A3, m.D[:3] * d_c)
    x_ss = scipy.optimize.fsolve(lambda x: A3 @ x + m.D[:3] * d_c + m.f(np.append(x, 0.0))[:3], x_lin)
    print(f"\nconstant d = {d_c}: final psi_e with integral {e_i[-1]:.2e} rad, without {e_n[-1]:.4f} rad "
          f"(predicted equilibrium {x_ss[2]:.4f}, linear {x_lin[2]:.4f})")
    assert abs(e_i[-1]) < 1e-3
    assert abs(e_n[-1]) > 0.05
    assert e_n[-1] == pytest.approx(x_ss[2], rel=1e-3)
    assert np.std(e_n[-int(10 / DT):]) < 1e-4   # it is a steady offset, not a transient


def test_heading_integrator_anti_windup():
    integ = HeadingIntegrator()
    # u = u_rest + gain * psi_I with u_rest already beyond the limit: positive error would push further.
    for k in range(10):
        integ.update(k * 0.1, 1.0, u_rest=1.0, gain=1.0, limit=0.6)
    assert integ.value == 0.0 and integ.held_steps == 9
    # The error reverses: the increment pulls the command back in and is accepted.
    integ.update(1.0, -1.0, u_rest=1.0, gain=1.0, limit=0.6)
    integ.update(1.1, -1.0, u_rest=1.0, gain=1.0, limit=0.6)
    assert integ.value == pytest.approx(-0.1)


# --- PID ----------------------------------------------------------------------------------

def test_pid_gains_place_the_poles(design):
    wn, z, ratio = 0.3, 0.9, 0.25
    g = pid_gains(design.model, wn, z, ratio)
    want = [complex(-z * wn, wn * math.sqrt(1 - z * z)), complex(-z * wn, -wn * math.sqrt(1 - z * z)), -ratio * wn]
    for p in want:
        assert np.min(np.abs(g.poles - p)) < 1e-9
    assert np.all(g.poles.real < 0)
    K, T = nomoto_first_order(design.model)
    assert K > 0 and T > 0 and g.Kp > 0 and g.Kd > 0 and g.Ki > 0   # positive rudder turns to positive psi


def test_pid_tracks_30_degree_step(design):
    """Constant disturbance from t = 0 (rejected by the integral), then a 30 deg step at 60 s."""
    t_step = 60.0
    ref = HeadingReference([(0.0, 0.0), (t_step, math.radians(30))])
    run = simulate(design, lambda ws: make_controller("pid", design, dt=DT, reference=ref), 220.0,
                   wave_scale=0.0, d_const=2.0)
    e = run.psi_e(ref)
    i_step = int(t_step / DT)
    assert abs(e[i_step - 1]) < 2e-3                                   # d rejected before the step
    over = -np.min(e[i_step:]) / math.radians(30)
    print(f"\nPID 30 deg step with constant d: final psi_e {e[-1]:.2e} rad, overshoot {100 * over:.1f} %, "
          f"max |rudder| {np.max(np.abs(run.rudder)):.3f} rad")
    assert np.max(np.abs(run.rudder)) == pytest.approx(math.radians(35))   # it saturated
    assert abs(e[-1]) < 1e-3 and np.max(np.abs(e[-int(20 / DT):])) < 2e-3
    assert over < 0.25


# --- open-loop manoeuvres -------------------------------------------------------------------

@pytest.mark.parametrize("name, deg", [("zigzag10", 10.0), ("zigzag20", 20.0)])
def test_zigzag_switches_at_the_heading_thresholds(design, name, deg):
    run = simulate(design, lambda ws: make_controller(name, design, dt=DT), 100.0, wave_scale=0.0)
    zz = run.controller
    assert isinstance(zz, ZigZag) and zz.turn_sign == 1
    sw = zz.switches
    assert len(sw) >= 4
    thr = math.radians(deg)
    max_step = np.max(np.abs(run.r)) * DT
    for k, s in enumerate(sw):
        side = 1 if k % 2 == 0 else -1                       # first rudder positive, heading turns positive
        assert side * s.heading_change_rad >= thr
        assert side * s.heading_change_rad <= thr + max_step + 1e-12
        assert s.rudder_rad == pytest.approx(-side * thr)     # reversed
    assert run.rudder[0] == pytest.approx(thr)
    # Detecting the turn direction from the response gives the same switches.
    run2 = simulate(design, lambda ws: make_controller(name, None, dt=DT), 100.0, wave_scale=0.0)
    assert [s.t for s in run2.controller.switches] == [s.t for s in sw]


def test_rudder_step():
    step = RudderStep(0.2, 3.0)
    m = Meas(0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0)
    assert step.update(2.99, m) == 0.0 and step.update(3.0, m) == 0.2
    assert RudderStep(1.0, 0.0).update(0.0, m) == pytest.approx(math.radians(35))


# --- receding-horizon compensation --------------------------------------------------------

def test_select_order_remark_3():
    table3 = [15.2455, 11.3397, 10.1086, 9.7592, 9.7452]
    assert select_order(table3, 0.05, 6) == (4, None)                 # the paper's u_4
    assert select_order([1.0, 0.9, 1.5], 0.05, 6) == (2, "grew")
    assert select_order([1.0, 19.0], 0.05, 6) == (1, "grew")          # k = 1: g = 0
    assert select_order([1.0, 0.8, math.inf], 0.05, 6) == (2, "diverged")
    assert select_order([1.0, 0.8, 0.6], 0.05, 3) == (3, "not_converged")
    assert select_order([1.0, 0.8], 0.05, 6) == (2, "undecided")
    assert select_order([1.0], 0.05, 1) == (1, None)


def test_receding_cost_and_safeguard(design):
    """Paper setup: every replan grows J at k = 2, so the safeguard keeps g = 0 and the
    commands equal the uncompensated law's; small waves: N = 2 is used and counted."""
    T = 20.0
    rec = simulate(design, lambda ws: make_controller("odrc-oracle", design, dt=DT, wave_state=ws,
                                                      rudder_limit_rad=INF, compensation="receding"), T)
    plain = simulate(design, lambda ws: make_controller("odrc-oracle", design, dt=DT, wave_state=ws,
                                                        rudder_limit_rad=INF), T)
    st = rec.controller.plan_stats
    assert st.replans == int(T) and st.grew == st.replans and st.order_counts == {1: st.replans}
    np.testing.assert_allclose(rec.rudder, plain.rudder, rtol=0, atol=1e-12)
    small = simulate(design, lambda ws: make_controller("odrc", design, dt=DT, rudder_limit_rad=INF,
                                                        compensation="receding"), T, wave_scale=0.0, psi0=-0.5)
    st2 = small.controller.plan_stats
    print(f"\nreceding replans: paper setup mean {1e3 * st.wall_s_mean:.2f} ms max {1e3 * st.wall_s_max:.2f} ms "
          f"orders {st.order_counts}; calm, psi_e(0) = 0.5: mean {1e3 * st2.wall_s_mean:.2f} ms "
          f"max {1e3 * st2.wall_s_max:.2f} ms orders {st2.order_counts} safeguard {st2.safeguard_events}")
    assert st2.order_counts.get(2, 0) > 0
    assert sum(st2.order_counts.values()) == st2.replans


# --- interface, determinism, factory ----------------------------------------------------------

def test_interface_and_reset_determinism(design):
    for name in ("odrc", "odrc-oracle", "lqr", "pid", "step", "zigzag10", "zigzag20"):
        first = simulate(design, lambda ws: make_controller(name, design, dt=DT, reference=0.2, wave_state=ws), 8.0)
        ctrl = first.controller
        assert isinstance(ctrl, Controller) and ctrl.name == name
        ctrl.reset()
        again = simulate(design, lambda ws: ctrl, 8.0)   # same object after reset()
        np.testing.assert_array_equal(first.rudder, again.rudder)
        assert np.all(np.isfinite(first.rudder)) and np.max(np.abs(first.rudder)) <= math.radians(35) + 1e-15


def test_time_must_not_run_backwards(design):
    ctrl = make_controller("lqr", design, dt=DT)
    m = Meas(1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0)
    ctrl.update(1.0, m)
    with pytest.raises(ConfigError, match="reset"):
        ctrl.update(0.5, m)


@pytest.mark.parametrize("kwargs, field", [
    (dict(name="mpc"), "controller"),
    (dict(name="lqr", gain=3), "lqr.gain"),
    (dict(name="odrc", compensation="full"), "odrc.compensation"),
    (dict(name="odrc-oracle"), "odrc-oracle.wave_state"),
    (dict(name="mavlink"), "controller"),
    (dict(name="odrc-oracle", derivative="measured", wave_state=lambda: np.zeros(4)), "odrc-oracle.derivative"),
    (dict(name="lqr", integral="yes"), "lqr.integral"),
    (dict(name="pid", method="ziegler"), "pid.method"),
    (dict(name="pid", damping=-1.0), "pid.damping"),
    (dict(name="zigzag", rudder_rad=0.1), "zigzag.heading_rad"),
    (dict(name="step", rudder_limit_rad=0.0), "rudder_limit_rad"),
    (dict(name="lqr", dt=0.0), "lqr.dt"),
    (dict(name="odrc", max_iterations=0), "odrc.max_iterations"),
])
def test_factory_rejects_bad_input(design, kwargs, field):
    kwargs = dict(kwargs)
    name = kwargs.pop("name")
    dt = kwargs.pop("dt", DT)
    with pytest.raises(ConfigError) as info:
        make_controller(name, design, dt=dt, **kwargs)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(field), msg
    assert "expected" in msg or "accepted" in msg


def test_factory_needs_a_design_for_feedback():
    with pytest.raises(ConfigError, match="design"):
        make_controller("lqr", None, dt=DT)


@pytest.mark.parametrize("name", ["odrc", "odrc-oracle"])
def test_odrc_in_calm_water_has_no_exosystem_and_tracks(name):
    calm = design_odrc(printed_model("signed"), np.eye(4), 5.0, np.zeros((0, 0)), np.zeros((1, 0)))
    ref = HeadingReference([(0.0, 0.0), (1.0, math.radians(20.0))])
    ctrl = make_controller(name, calm, dt=DT, reference=ref, wave_state=lambda: np.zeros(0), rudder_limit_rad=INF)
    run = simulate(calm, lambda ws: ctrl, 80.0, wave_scale=0.0)
    assert ctrl.w_hat.shape == (0,)
    assert abs(run.psi_e(ref)[-1]) < 1e-3


# --- the registry ---------------------------------------------------------------------------

def _options_for(name):
    return {"rudder_rad": 0.1, "heading_rad": 0.1} if name == "zigzag" else {}


def test_every_in_process_entry_builds_as_its_flags_say(design):
    """Each builder makes a working controller; a design and the wave state are needed exactly
    where the entry says so."""
    from odrc.controllers.registry import IN_PROCESS_NAMES, REGISTRY

    meas = Meas(0.0, 0.1, 0.0, 0.0, 2.0, 0.0, 0.0)
    for name in (n for n in IN_PROCESS_NAMES if REGISTRY[n].origin == "shipped"):   # plug-ins: test_plugins.py
        spec = REGISTRY[name]
        ctrl = make_controller(name, design, dt=DT, wave_state=lambda: np.zeros(4), **_options_for(name))
        assert isinstance(ctrl, Controller), name
        assert math.isfinite(ctrl.update(0.0, meas)), name
        if spec.needs_design:
            with pytest.raises(ConfigError, match=f"^{name}.design = None"):
                make_controller(name, None, dt=DT, wave_state=lambda: np.zeros(4), **_options_for(name))
        else:
            make_controller(name, None, dt=DT, **_options_for(name))
        if spec.needs_wave_state:
            with pytest.raises(ConfigError, match=f"^{name}.wave_state = None"):
                make_controller(name, design, dt=DT, **_options_for(name))
        else:
            make_controller(name, design, dt=DT, **_options_for(name))


def test_registry_flags_are_consistent():
    """What the autopilot flies and the suite runs by default must be in-process closed loops;
    an external pilot has no builder to take options."""
    from odrc.controllers.registry import (AUTOPILOT_NAMES, CLOSED_LOOP, CLOSED_LOOP_NAMES, CONTROLLER_NAMES,
                                           IN_PROCESS_NAMES, MANOEUVRE_NAMES, REGISTRY, names)

    assert set(AUTOPILOT_NAMES) | set(names(in_suite=True)) <= set(CLOSED_LOOP_NAMES)
    assert set(CLOSED_LOOP_NAMES) | set(MANOEUVRE_NAMES) == set(IN_PROCESS_NAMES)
    peers = [REGISTRY[n] for n in CONTROLLER_NAMES if n not in IN_PROCESS_NAMES]
    assert [p.name for p in peers] == ["mavlink", "ardupilot", "px4"]
    assert all(REGISTRY[n].origin == "entry point" for n in AUTOPILOT_NAMES[3:])
    assert all(p.kind == CLOSED_LOOP and not p.options and not p.needs_design for p in peers)


def test_names_derived_from_the_registry_are_what_each_command_accepts():
    from hil.autopilot import AUTOPILOT_CONTROLLERS
    from odrc.controllers.registry import AUTOPILOT_NAMES, CLOSED_LOOP_NAMES
    from odrc.regress.cases import DEFAULT_CONTROLLERS
    from odrc.sweep.grid import Grid

    shipped = ("odrc", "lqr", "pid")   # then any installed plug-in (the example package in CI)
    assert AUTOPILOT_CONTROLLERS == AUTOPILOT_NAMES and AUTOPILOT_NAMES[:3] == shipped
    assert DEFAULT_CONTROLLERS == ("odrc", "lqr", "pid")
    assert Grid("s", 1.0, CLOSED_LOOP_NAMES, (0.0,), (0.0,), (0.0,), (0.0,), (0,)).controllers == CLOSED_LOOP_NAMES
    for name in ("zigzag10", "mavlink"):
        with pytest.raises(ConfigError, match=f"--controllers: '{name}' is not accepted"):
            Grid("s", 1.0, (name,), (0.0,), (0.0,), (0.0,), (0.0,), (0,))
