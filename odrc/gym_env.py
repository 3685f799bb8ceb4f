"""A Gymnasium environment: a policy steers the rudder of a scenario's run, one exchange per step.

``odrc/HeadingControl-v0`` is registered when this module is imported.  Gymnasium 1.x has no
plugin discovery (it was removed in 1.0), so the id names the module that registers it::

    import gymnasium
    env = gymnasium.make("odrc.gym_env:odrc/HeadingControl-v0", scenario="rough")

(or ``import odrc.gym_env`` once, then ``gymnasium.make("odrc/HeadingControl-v0", ...)``).
Nothing else in odrc imports this module, so odrc works without gymnasium (the ``[gym]``
extra).

The environment drives the one run loop (:class:`odrc.run_loop.Run`, rows kept in memory)
with :class:`PolicySource` as the rudder source: ``env.step(action)`` is one exchange, so an
episode is the run ``odrc run`` makes, with the policy in the controller's place.  Spaces,
reward, episode ends and seeding: ``docs/gym.md``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, SupportsFloat

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as exc:          # the optional extra
    raise ImportError(f"odrc.gym_env needs gymnasium ({exc}): pip install 'odrc[gym]'") from exc

from .errors import ConfigError, SimulationError, check_range
from .metrics import index_integrand
from .recorder import wrap_to_pi
from .run_loop import RUNAWAY_SWAY_M_S, RUNAWAY_YAW_RATE_RAD_S, Cadence, Run, RunResult, RunSetup
from .runner import prepare_run
from .scenario import Scenario, load_scenario
from .scenario_objects import exosystem_state_of
from .stop import StopRequest

__all__ = ["ENV_ID", "HeadingControlEnv", "PolicySource", "OBSERVATION_NAMES", "WAVE_STATES", "WaveEstimate",
           "register"]

#: The id under which :func:`register` puts the environment.
ENV_ID = "odrc/HeadingControl-v0"
#: The first five entries of an observation (SI units, radians).
OBSERVATION_NAMES = ("psi_e", "r", "v", "rudder", "psi_i")
#: The largest run seed (its sensors' seed + 2 is a scenario seed, at most 2^31 - 1).
_SEED_HIGH = 2**31 - 3


class PolicySource:
    """The rudder source of the environment (an :class:`odrc.run_loop.RudderSource`).

    Each exchange returns :attr:`command`, the rudder the policy set (rad) before the
    exchange; the last, report-only exchange logs the command the plant holds, as
    :class:`odrc.runner.ControllerSource` does.  One exchange per control period
    (``plant.control_dt_s``), a row per exchange.
    """

    extra_columns: tuple[str, ...] = ()
    swallowed: tuple[type[BaseException], ...] = ()

    def __init__(self) -> None:
        self.command = 0.0
        self.reference: Any = None

    def prepare(self, plant: Any, setup: RunSetup) -> Cadence:
        self.reference = setup.reference
        dt = setup.control_dt_s
        return Cadence(dt, int(round(dt / setup.plant.physics_dt_s)))

    def start(self, out_dir: Path | None, stop: StopRequest) -> None:
        return None

    def exchange(self, meas: Any, k: int, last: bool) -> float:
        return float(meas.rudder_cmd) if last else self.command

    def row(self, meas: Any) -> tuple[float, dict[str, float]]:
        return self.reference(meas.t), {}

    def metrics(self, wall_s: float) -> dict[str, Any]:
        return {}

    def finish(self, status: str, message: str) -> None:
        pass


#: What ``observe_wave_state`` may append: nothing, the true exosystem state, the observer's estimate.
WAVE_STATES = ("none", "true", "observer")


class WaveEstimate:
    """The ODRC observer's wave state estimate w_hat (28), from the measurements of a run.

    d over each control interval from the residual of rows 1-2 of (7), the difference form
    (:class:`odrc.controllers.observer.ResidualDisturbance`), then the observer's exact ZOH step
    (:class:`odrc.controllers.observer.WaveObserver`): what ``odrc``'s controller computes
    from the same measurements.  Called once per measurement (a repeated time is not a step).
    """

    def __init__(self, design: Any, dt: float) -> None:
        from .controllers.observer import ResidualDisturbance, WaveObserver

        self._residual = ResidualDisturbance(design.model, design.D)
        self._observer = WaveObserver(design.F, design.H, design.L, dt)
        self._prev: tuple[float, float, float] | None = None
        self._t: float | None = None

    def __call__(self, meas: Any) -> np.ndarray:
        s1 = (float(meas.v), float(meas.r), float(meas.rudder))
        t = float(meas.t)
        if self._prev is not None and t > self._t:
            h = t - self._t
            self._observer.step(self._residual.over_interval(h, self._prev, s1, False), h)
        if self._t is None or t > self._t:
            self._prev, self._t = s1, t
        return self._observer.w_hat.copy()


def _check_seed(seed: Any) -> int | None:
    """A run seed: None, or an integer (numpy's too) >= 0, as Gymnasium takes them.  A seed above
    2^31 - 3 (its sensors' seed + 2 must be a scenario seed, at most 2^31 - 1) is folded into
    that range by numpy's SeedSequence, so distinct large seeds stay distinct runs."""
    if isinstance(seed, np.integer):
        seed = int(seed)
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed = {seed!r}: expected an integer >= 0")
    if seed <= _SEED_HIGH:
        return seed
    return int(np.random.SeedSequence(seed).generate_state(1, np.uint64)[0] % (_SEED_HIGH + 1))


def _mujoco_time(n_steps: int, h: float) -> float:
    """MuJoCo's clock after ``n_steps`` steps of ``h`` from 0: each step adds h, rounded
    (``mj_advance``; :func:`odrc.plant.kernel.stage_time`), so this is the last row's t."""
    t = 0.0
    for _ in range(n_steps):
        t += h
    return t


def _component_grid(sc: Scenario) -> np.ndarray:
    """The frequencies (rad/s) of every wave component the scenario defines, before
    :func:`odrc.scenario_objects.build_sea` drops those a seed's sea gives no load."""
    from . import waves

    w = sc.sections["wave"]
    if w["spectrum"] == "none" or (w["significant_height_m"] == 0.0 and w["gains"] is None):
        return np.zeros(0)
    if w["frequencies_rad_s"] is not None:
        return np.asarray(w["frequencies_rad_s"], float)
    # the bins do not depend on the seed (only the phases do)
    return waves.discretise_spectrum(None, w["omega_min_rad_s"], w["omega_max_rad_s"], w["components"], 0,
                                     significant_height_m=w["significant_height_m"], kind=w["spectrum"],
                                     gamma=w["gamma"]).omega


class HeadingControlEnv(gymnasium.Env):
    """Heading control of the AUV in a scenario's sea: the action is the rudder command.

    Parameters
    ----------
    scenario : str, path or Scenario
        A shipped scenario's name or a TOML file (:func:`odrc.scenario.load_scenario`).
    duration_s : float, optional
        Episode length (simulated s); default the scenario's ``run.duration_s``.
    seed : int, optional
        Run seed of the first episode if the first ``reset`` gives none; None: the
        scenario's own seeds (the run ``odrc run`` makes without ``--seed``).
    observe_wave_state : bool or {"true", "observer"}
        Append a wave exosystem state to the observation: ``"observer"``, the estimate w_hat of
        the ODRC design's Luenberger observer (28), driven by the measurement as ``odrc``
        drives its own; ``True`` or ``"true"``, the true w (what ``odrc-oracle`` is handed).

    Attributes
    ----------
    observation_space : Box (5,) or (5 + 2 M,), float64
        ``[psi_e, r, v, rudder, psi_i]`` (rad, rad/s, m/s, rad, rad s), then with
        ``observe_wave_state`` ``[a cos theta_i]`` and ``[-a omega_e,i sin theta_i]`` for the
        M components of the scenario's spectrum (a component a seed's sea drops reads 0).
        Bounds: ``docs/gym.md``.
    action_space : Box (1,), float32, [-1, 1]
        The rudder command over the rudder limit: u = action x ``rudder_limit_rad``.  A
        float64 action is used as it is (float64 arithmetic); beyond [-1, 1] the plant clips
        the command to the limit (counted in the metrics' ``rudder_clipped_steps``).
    setup : RunSetup
        The episode's sea, design, plant configuration and heading reference (after reset).
    measurement : odrc.plant.Measurement
        The plant's state the observation is made of (after reset): what a controller of
        :mod:`odrc.controllers` steers from.
    result : RunResult or None
        The last finished episode's run: its metrics and, in ``columns``, its log.

    Notes
    -----
    reward_k = -(dt_k (f_k + f_{k+1}) / 2) / T with f = x^T Q x + R delta^2
    (:func:`odrc.metrics.index_integrand`) at the rows k and k + 1 and T the episode's
    length: the return of a full episode is -J (16) as ``odrc run`` reports it.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: str | Path | Scenario = "paper", duration_s: float | None = None,
                 seed: int | None = None, observe_wave_state: bool | str = False) -> None:
        super().__init__()
        self._sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        if duration_s is not None:
            duration_s = check_range("duration_s", duration_s, 0.0, None, low_open=True)
        seed = _check_seed(seed)
        if isinstance(observe_wave_state, (bool, np.bool_)):
            observe_wave_state = "true" if observe_wave_state else "none"
        if observe_wave_state not in WAVE_STATES:
            raise ConfigError(f"observe_wave_state = {observe_wave_state!r}: expected false, true, or one of "
                              f"{', '.join(WAVE_STATES)}")
        self.wave_state_kind = str(observe_wave_state)
        self._duration_s = duration_s
        self._seed0 = seed
        self._first_reset = True
        self._observe_wave = self.wave_state_kind != "none"
        setup = prepare_run(self._sc, seed=seed, duration_s=duration_s)
        self._cached: tuple[int | None, RunSetup] = (seed, setup)
        pcfg = setup.plant
        self.rudder_limit_rad = float(pcfg.rudder_limit_rad)
        self.control_dt_s = float(setup.control_dt_s)
        steps = int(round(setup.control_dt_s / pcfg.physics_dt_s))
        self._n = int(round(setup.duration_s / setup.control_dt_s))
        #: The episode's length T (s): the last row's time, MuJoCo's clock after n exchanges.
        self.episode_s = _mujoco_time(self._n * steps, pcfg.physics_dt_s)
        self._grid = _component_grid(self._sc) if self._observe_wave else np.zeros(0)
        low, high = self._bounds(setup)
        self._low, self._high = low, high
        self.observation_space = spaces.Box(low, high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.setup: RunSetup | None = None
        self.result: RunResult | None = None
        self._run: Run | None = None
        self._source = PolicySource()
        self._wave_state: Any = None
        self._last_meas: Any = None

    # -- spaces -----------------------------------------------------------------------------
    def _bounds(self, setup: RunSetup) -> tuple[np.ndarray, np.ndarray]:
        """Finite bounds that every state of a run that has not diverged satisfies (docs/gym.md)."""
        # |psi_I| <= 1.5 pi T: each trapezoid step averages an error in [-pi, pi] and its
        # continuation across +-pi, within pi of it
        high = [math.pi, RUNAWAY_YAW_RATE_RAD_S, RUNAWAY_SWAY_M_S, self.rudder_limit_rad,
                1.5 * math.pi * self.episode_s]
        if self._grid.size:
            from .wave_kinematics import wave_number

            a = setup.sea.amplitude_scale
            k = wave_number(self._grid, setup.plant.seabed_depth_m)
            # |omega_e| <= omega + k |V| with |V| the hull's speed through the water: surge up to
            # twice its set speed, sway up to the runaway bound
            speed = 2.0 * abs(self._sc.sections["model"]["speed_m_s"]) + RUNAWAY_SWAY_M_S
            high = np.concatenate([high, np.full(self._grid.size, a), a * (self._grid + k * speed)])
        high = np.asarray(high, dtype=np.float64)
        return -high, high

    # -- Gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: a new run of the scenario (a new plant).

        ``seed`` is the run seed (:func:`odrc.runner.prepare_run`: sea, current and sensors);
        without one, the first reset takes the constructor's ``seed`` (None: the scenario's
        own seeds) and later ones draw a run seed from :attr:`np_random`, which the last
        seed given seeded (Gymnasium's contract: equal seeds, equal episodes, and the
        resets without a seed after them continue deterministically).
        """
        seed = _check_seed(seed)
        first, self._first_reset = self._first_reset, False
        if seed is None and first and self._seed0 is not None:
            seed = self._seed0
        super().reset(seed=seed)
        if seed is not None:
            run_seed: int | None = seed
        elif first:
            run_seed = None
        else:
            run_seed = int(self.np_random.integers(0, _SEED_HIGH))
        self._close_run()
        setup = self._setup_for(run_seed)
        source = self._source = PolicySource()
        run = Run(setup, source, out_dir=None, title=f"{self._sc.name} / gymnasium",
                  labels={"scenario": self._sc.name, "controller": "gymnasium", "seed": run_seed},
                  plots=False, progress=False, signals=False)
        run.open()
        try:
            if not run.start():
                raise SimulationError(f"scenario {self._sc.name}: the run could not start ({run.message})")
        except BaseException:
            run.close()
            raise
        self._run, self.setup = run, setup
        if not self._grid.size:
            self._wave_state = None
        elif self.wave_state_kind == "observer":
            self._wave_state = WaveEstimate(setup.design, setup.control_dt_s)
        else:
            true_state = exosystem_state_of(run.plant, setup.sea)
            self._wave_state = lambda meas: true_state()
        if self._wave_state is not None:
            self._slots = np.array([int(np.argmin(np.abs(self._grid - w))) for w in setup.sea.omega], dtype=int)
        obs, self._f, psi_ref = self._observe(run.measurement)
        return obs, {"t": run.measurement.t, "psi_ref": psi_ref, "seed": run_seed}

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """One exchange of the run: the rudder u = action x ``rudder_limit_rad`` for one control period."""
        run = self._run
        if run is None:
            raise RuntimeError("HeadingControlEnv.step: no episode is running; call reset() first"
                               + (" (the last one has ended)" if self._last_meas is not None else ""))
        if run.ended:           # an error propagated from an exchange
            raise RuntimeError(f"HeadingControlEnv.step: the episode's run ended ({run.status}: {run.message}); "
                               "call reset()")
        self._source.command = self.rudder_command(action)
        t0, f0 = run.measurement.t, self._f
        run.exchange()
        meas = run.measurement
        if run.status == "diverged":
            # the run's J stops at the last valid row: this step adds nothing to the return
            obs = np.clip(np.nan_to_num(self._observe(meas, integrand=False)[0]), self._low, self._high)
            info = {"t": meas.t, "psi_ref": self._source.reference(meas.t)}
            info["metrics"] = self._finish()
            return obs, 0.0, True, False, info
        obs, f1, psi_ref = self._observe(meas)
        self._f = f1
        reward = -((meas.t - t0) * (f1 + f0) / 2.0) / self.episode_s
        info: dict[str, Any] = {"t": meas.t, "psi_ref": psi_ref}
        truncated = run.k == run.n
        if truncated:
            run.exchange()          # the last exchange only logs its row, as every run's does
            info["metrics"] = self._finish()
        return obs, reward, False, truncated, info

    def close(self) -> None:
        """Release the plant (the episode's run is closed and writes nothing); safe twice."""
        self._close_run()
        super().close()

    # -- what a controller needs --------------------------------------------------------------
    @property
    def measurement(self) -> Any:
        """The plant's measurement the last observation was made from."""
        if self._last_meas is None:
            raise RuntimeError("HeadingControlEnv.measurement: call reset() first")
        return self._last_meas

    def rudder_command(self, action: Any) -> float:
        """The rudder command (rad) of an action: action x ``rudder_limit_rad`` in float64.

        Raises
        ------
        ConfigError
            An action of another shape than (1,), or not a finite number.
        """
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ConfigError(f"action = {action!r}: expected an array of shape (1,) holding a number "
                              "in [-1, 1]") from None
        if a.shape not in ((1,), ()):
            raise ConfigError(f"action: shape {a.shape}: expected shape (1,), a number in [-1, 1] "
                              "(the rudder command over its limit)")
        x = float(a.reshape(-1)[0])
        if not math.isfinite(x):
            raise ConfigError(f"action = {x!r}: expected a finite number in [-1, 1] "
                              "(beyond it the command is clipped to the rudder limit)")
        return x * self.rudder_limit_rad

    # -- inside -----------------------------------------------------------------------------
    def _setup_for(self, run_seed: int | None) -> RunSetup:
        """The run's setup; the last one is kept (a seed reset again rebuilds nothing)."""
        seed, setup = self._cached
        if seed != run_seed:
            setup = prepare_run(self._sc, seed=run_seed, duration_s=self._duration_s)
            self._cached = (run_seed, setup)
        return setup

    def _observe(self, meas: Any, integrand: bool = True) -> tuple[np.ndarray, float, float]:
        """The observation of ``meas``, f of the row the run will log for it, and psi_ref."""
        run = self._run
        self._last_meas = meas
        psi_ref = self._source.reference(meas.t)
        psi_e = wrap_to_pi(psi_ref - meas.psi)                    # the log's psi_e
        psi_i = run.psi_i_at(meas.t, math.remainder(psi_ref - meas.psi, 2 * math.pi))
        obs = np.array([psi_e, meas.r, meas.v, meas.rudder, psi_i])
        if self._wave_state is not None:
            n = self._grid.size
            w = np.zeros(2 * n)
            state = np.asarray(self._wave_state(meas), float)
            m = state.size // 2
            w[self._slots] = state[:m]
            w[n + self._slots] = state[m:]
            obs = np.concatenate([obs, w])
        obs = np.clip(obs, self._low, self._high)
        f = float(index_integrand(meas.v, meas.r, psi_e, psi_i, meas.rudder, self.setup.design.Q,
                                  float(self.setup.design.R[0, 0]))[0]) if integrand else math.nan
        return obs, f, psi_ref

    def _finish(self) -> dict[str, Any]:
        """Close the episode's run; its metrics (a copy: infos must not share objects)."""
        run, self._run = self._run, None
        self.result = run.close()
        return dict(self.result.metrics)

    def _close_run(self) -> None:
        run, self._run = self._run, None
        if run is not None:
            self.result = run.close()


def register() -> None:
    """Register :data:`ENV_ID` with Gymnasium (done when this module is imported)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:HeadingControlEnv")


register()
