"""The Gymnasium environment odrc/HeadingControl-v0: real MuJoCo, real processes, short episodes.

The environment is the one run loop pulled one exchange per step, so an episode steered by
odrc's LQR is the run ``odrc run --controller lqr`` makes, and its return is -J.
"""

import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import gymnasium  # noqa: E402  (the test extra installs it: a missing gymnasium fails, never skips)

from odrc.controllers import make_controller  # noqa: E402
from odrc.errors import ConfigError  # noqa: E402
from odrc.gym_env import ENV_ID, OBSERVATION_NAMES, HeadingControlEnv  # noqa: E402
from odrc.runner import run_scenario  # noqa: E402
from odrc.scenario import load_scenario  # noqa: E402

#: The id with the module that registers it: Gymnasium 1.x imports the module itself.
QUALIFIED_ID = f"odrc.gym_env:{ENV_ID}"
#: The printed model read as plain squares has a finite escape under a 10 deg rudder
#: (tests/test_runner.py::test_blow_up_stops_with_a_clear_message_and_keeps_the_log).
ESCAPE_TOML = '[model]\nkind = "printed"\nreading = "squares"\n[wave]\nspectrum = "none"\n[rudder]\nlimit_deg = 35.0\n'


def _episode(env, actions, seed=None):
    """(observations, rewards, infos) of an episode of the given actions (cycled), to its end."""
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], [info]
    k = 0
    while True:
        obs, reward, terminated, truncated, info = env.step(actions[k % len(actions)])
        observations.append(obs)
        rewards.append(reward)
        infos.append(info)
        k += 1
        if terminated or truncated:
            return np.array(observations), np.array(rewards), infos


def test_the_environment_passes_gymnasiums_checker():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(QUALIFIED_ID, scenario="rough", duration_s=1.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)                    # also makes and closes a second env from the spec
    assert not [str(w.message) for w in caught if "gymnasium" in str(w.filename)]
    env.close()
    env.close()                                     # twice is fine


def test_import_odrc_registers_the_bare_id_without_loading_the_plant():
    script = """
import sys
import odrc
import gymnasium
assert "odrc.gym_env" not in sys.modules and "mujoco" not in sys.modules
env = gymnasium.make("odrc/HeadingControl-v0", scenario="rough", duration_s=0.2)
obs, info = env.reset(seed=1)
assert obs.shape == (5,) and type(env.unwrapped).__name__ == "HeadingControlEnv"
env.close()
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_make_by_id_needs_no_import_of_odrc_and_takes_a_toml_path(tmp_path):
    toml = tmp_path / "mine.toml"
    toml.write_text(_rough_variant())
    script = f"""
import sys
import numpy as np
import gymnasium
assert "odrc" not in sys.modules
for scenario in ("rough", {str(toml)!r}):
    env = gymnasium.make({QUALIFIED_ID!r}, scenario=scenario, duration_s=0.2)
    obs, info = env.reset(seed=1)
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(np.array([0.5], dtype=np.float32))
    assert truncated and not terminated and info["metrics"]["status"] == "completed"
    print(scenario.rsplit("/", 1)[-1], env.unwrapped.spec.id, obs.shape, info["metrics"]["scenario"])
    env.close()
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == [f"rough {ENV_ID} (5,) rough", f"mine.toml {ENV_ID} (5,) mine"]


def _rough_variant() -> str:
    """The rough scenario under another name, turned 20 degrees, as a TOML file of one's own."""
    from importlib import resources

    text = (resources.files("odrc.scenarios") / "rough.toml").read_text()
    return text.replace('name = "rough"', 'name = "mine"') + '\n[reference]\nheading_deg = 20.0\n'


def test_odrc_imports_and_runs_without_gymnasium(tmp_path):
    script = """
import sys
sys.modules["gymnasium"] = None          # as if not installed: `import gymnasium` raises
import odrc, odrc.runner, odrc.run_loop, odrc.cli
from odrc.runner import run_scenario
from odrc.scenario import load_scenario
res = run_scenario(load_scenario("calm"), controller="lqr", duration_s=0.2, out_dir="run", plots=False)
assert res.status == "completed"
try:
    import odrc.gym_env
except ImportError as exc:
    print(exc)
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert "odrc.gym_env needs gymnasium" in out.stdout and "pip install 'odrc[gym]'" in out.stdout


def test_no_other_module_of_odrc_imports_gymnasium_or_the_environment():
    """Only odrc/gym_env.py, and odrc/__init__.py's registration (gymnasium only, guarded: the
    environment's module stays unimported, tested above)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    users = []
    for path in sorted((root / "odrc").rglob("*.py")):
        if path.parent.name == "odrc" and path.name in ("gym_env.py", "__init__.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [f"{node.module or ''}.{a.name}" for a in node.names] if isinstance(node, ast.ImportFrom) else []
            if any("gym_env" in n or n.split(".")[0] == "gymnasium" for n in names):
                users.append(f"{path.relative_to(root)}:{node.lineno}")
    assert not users, f"odrc modules that import gymnasium or odrc.gym_env: {users}"


def test_equal_seeds_give_identical_episodes_and_resets_without_a_seed_continue_deterministically():
    actions = [np.array([a], dtype=np.float32) for a in np.random.default_rng(0).uniform(-1, 1, 7)]
    a, b = (HeadingControlEnv("rough", duration_s=0.6) for _ in range(2))
    try:
        first = _episode(a, actions, seed=7)
        second = _episode(b, actions, seed=7)
        np.testing.assert_array_equal(first[0], second[0])                 # to the bit
        np.testing.assert_array_equal(first[1], second[1])
        assert [i["t"] for i in first[2]] == [i["t"] for i in second[2]]
        assert first[2][0]["seed"] == 7
        other = _episode(b, actions, seed=8)
        assert not np.array_equal(other[0], first[0])                      # another sea
        # reset(seed=7) then reset(): the run seed of the second comes from np_random, seeded by 7
        _episode(b, actions, seed=7)
        cont_a, cont_b = _episode(a, actions), _episode(b, actions)
        assert cont_a[2][0]["seed"] == cont_b[2][0]["seed"] != 7
        np.testing.assert_array_equal(cont_a[0], cont_b[0])
        np.testing.assert_array_equal(cont_a[1], cont_b[1])
    finally:
        a.close()
        b.close()


def test_the_first_reset_takes_the_constructors_seed_or_the_scenarios_own():
    with_seed, without = HeadingControlEnv("waves", duration_s=0.2, seed=5), HeadingControlEnv("waves", duration_s=0.2)
    try:
        assert with_seed.reset()[1]["seed"] == 5
        assert without.reset()[1]["seed"] is None                          # the scenario's own seeds
        assert isinstance(without.reset()[1]["seed"], int)                 # then drawn from np_random
    finally:
        with_seed.close()
        without.close()


@pytest.mark.parametrize("name, seed, duration_s", [("rough", 3, 5.0), ("heading-steps", 2, 12.0),
                                                     ("paper", None, 8.0)])
def test_odrcs_lqr_through_the_environment_returns_minus_J(tmp_path, name, seed, duration_s):
    sc = load_scenario(name)
    env = HeadingControlEnv(sc, duration_s=duration_s, seed=seed)
    obs, info = env.reset()
    setup, lim = env.setup, env.rudder_limit_rad
    ctrl = make_controller("lqr", setup.design, dt=setup.control_dt_s, reference=setup.reference,
                           rudder_limit_rad=lim)
    rewards, exact = [], 0
    while True:
        meas = env.measurement
        u = float(ctrl.update(meas.t, meas))
        action = np.array([u / lim])                   # float64: the command is scaled in float64
        exact += env.rudder_command(action) == u
        obs, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    env.close()
    ref = run_scenario(sc, controller="lqr", seed=seed, duration_s=duration_s, out_dir=tmp_path, plots=False,
                       progress=False)
    J = ref.metrics["J"]
    assert truncated and not terminated and len(rewards) == round(duration_s / setup.control_dt_s)
    assert -math.fsum(rewards) == pytest.approx(J, rel=1e-9)
    assert info["metrics"]["J"] == pytest.approx(J, rel=1e-9) and info["metrics"]["rows"] == ref.metrics["rows"]
    assert exact >= 0.5 * len(rewards)                 # (u / lim) * lim is u itself mostly, else 1 ulp off
    assert env.result.columns["t"][-1] == env.episode_s                    # T of the reward is the run's


def _vector_episode(venv, n_envs, steps, seed):
    actions = np.random.default_rng(1).uniform(-1, 1, (steps, n_envs, 1)).astype(np.float32)
    obs, info = venv.reset(seed=seed)
    out = [obs]
    ends = []
    for k in range(steps):
        obs, reward, terminated, truncated, info = venv.step(actions[k])
        out.append(obs)
        ends.append(truncated.copy())
    venv.close()
    return np.array(out), actions, np.array(ends)


def _single_episode(seed, actions, duration_s):
    env = HeadingControlEnv("rough", duration_s=duration_s)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        out.append(env.step(a)[0])
    env.close()
    return np.array(out)


def test_four_environments_in_one_process_run_side_by_side():
    # 0.2 s episodes (5 steps): step 6 is the autoreset of every sub-environment
    make = lambda: gymnasium.make(QUALIFIED_ID, scenario="rough", duration_s=0.2)  # noqa: E731
    obs, actions, ends = _vector_episode(gymnasium.vector.SyncVectorEnv([make] * 4), 4, 7, seed=20)
    assert obs.shape == (8, 4, 5) and ends[4].all() and not ends[:4].any()
    for i in range(4):                          # each is the episode of its seed, alone, to the bit
        alone = _single_episode(20 + i, actions[:5, i], 0.2)
        np.testing.assert_array_equal(obs[:6, i], alone)


def test_two_environments_in_two_processes():
    make = lambda: gymnasium.make(QUALIFIED_ID, scenario="rough", duration_s=0.2)  # noqa: E731
    obs, actions, ends = _vector_episode(gymnasium.vector.AsyncVectorEnv([make] * 2), 2, 7, seed=30)
    assert obs.shape == (8, 2, 5) and ends[4].all()
    for i in range(2):
        np.testing.assert_array_equal(obs[:6, i], _single_episode(30 + i, actions[:5, i], 0.2))


def test_observations_stay_in_their_box_and_the_wave_state_keeps_its_slots():
    env = HeadingControlEnv("rough", duration_s=4.0, observe_wave_state=True)
    space = env.observation_space
    assert space.shape == (5 + 2 * 16,) and space.dtype == np.float64 and np.all(np.isfinite(space.high))
    assert np.all(space.low == -space.high) and space.high[0] == math.pi and space.high[3] == env.rudder_limit_rad
    rng = np.random.default_rng(2)
    kept = []
    # seed 31: the sea drops one of the 16 components (no load at its direction); its slots read 0
    for seed in (31, 4):
        obs, rewards, infos = _episode(env, [np.array([a]) for a in rng.uniform(-1.5, 1.5, 100)], seed=seed)
        assert all(o in space for o in obs)
        n = env.setup.sea.n
        kept.append(n)
        dropped = np.all(obs[:, 5:] == 0.0, axis=0)
        assert dropped.sum() == 2 * (16 - n) and np.all(np.abs(obs[:, 5:21]).max(axis=0)[~dropped[:16]] > 0)
        # at t = 0 the exosystem state is a [cos eps_i, ...] of the kept components, in frequency order
        sea = env.setup.sea
        np.testing.assert_allclose(obs[0, 5:21][~dropped[:16]], sea.amplitude_scale * np.cos(sea.phases), atol=1e-12)
        assert infos[-1]["metrics"]["rudder_clipped_steps"] > 0             # |action| > 1 is clipped
        # the first five are the plant's state as the log holds it
        cols = env.result.columns
        np.testing.assert_array_equal(obs[:, :5], np.column_stack([cols[c] for c in OBSERVATION_NAMES]))
    assert kept == [15, 16]
    env.close()


def test_a_blow_up_terminates_the_episode(tmp_path):
    toml = tmp_path / "escape.toml"
    toml.write_text(ESCAPE_TOML)
    env = gymnasium.make(QUALIFIED_ID, scenario=str(toml), duration_s=200.0)
    obs, rewards, infos = _episode(env, [np.array([10.0 / 35.0])])
    m = infos[-1]["metrics"]
    assert m["status"] == "diverged" and "runaway state" in m["message"] and 20 < m["sim_s"] < 30
    assert rewards[-1] == 0.0 and obs[-1] in env.observation_space
    last_row = env.unwrapped.result.columns["t"][-1]
    assert -math.fsum(rewards) == pytest.approx(m["J"] * last_row / env.unwrapped.episode_s, rel=1e-9)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.array([0.0]))
    env.close()


@pytest.mark.parametrize("kwargs, message", [
    ({"scenario": "bogus"}, "scenario = 'bogus': unknown; expected a file path or one of "),
    ({"duration_s": -1}, "duration_s = -1: expected a number in (0, inf)"),
    ({"seed": -2}, "seed = -2: expected an integer >= 0"),
    ({"seed": 1.5}, "seed = 1.5: expected an integer >= 0"),
    ({"observe_wave_state": "yes"}, "observe_wave_state = 'yes': expected false, true, or one of none, true, "
                                    "observer"),
])
def test_bad_arguments_are_one_line_config_errors(kwargs, message):
    with pytest.raises(ConfigError) as err:
        gymnasium.make(QUALIFIED_ID, **({"scenario": "calm"} | kwargs))
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


@pytest.mark.parametrize("action, message", [
    (np.zeros(2), "action: shape (2,): expected shape (1,), a number in [-1, 1]"),
    (np.zeros((1, 1)), "action: shape (1, 1): expected shape (1,)"),
    (np.array([np.nan]), "action = nan: expected a finite number in [-1, 1]"),
    (np.array([np.inf], dtype=np.float32), "action = inf: expected a finite number in [-1, 1]"),
    ("left", "action = 'left': expected an array of shape (1,)"),
])
def test_bad_actions_are_one_line_config_errors(action, message):
    env = HeadingControlEnv("calm", duration_s=0.2)
    env.reset(seed=0)
    with pytest.raises(ConfigError) as err:
        env.step(action)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    env.step(np.array([0.0]))                     # the episode goes on
    env.close()


def test_large_seeds_are_folded_into_distinct_runs():
    from odrc.gym_env import _SEED_HIGH, _check_seed

    big = [2**31, 2**40 + 1, 2**63 - 1]
    folded = [_check_seed(s) for s in big]
    assert all(0 <= f <= _SEED_HIGH for f in folded) and len(set(folded)) == 3
    assert _check_seed(5) == 5 and _check_seed(np.int64(2**31)) == folded[0]
    env = HeadingControlEnv("paper", duration_s=0.2)
    try:
        assert env.reset(seed=2**40 + 1)[1]["seed"] == folded[1]
    finally:
        env.close()


def test_the_observer_wave_state_is_odrcs_estimate_and_converges_to_the_true_one():
    """Same seed and actions, one env observing the true w, one the observer's w_hat: w_hat starts
    at 0 and tracks w once the observer has converged (its poles are placed for a few periods)."""
    from odrc.gym_env import WAVE_STATES

    assert WAVE_STATES == ("none", "true", "observer")
    true_env = HeadingControlEnv("paper", duration_s=60.0, observe_wave_state="true")
    est_env = HeadingControlEnv("paper", duration_s=60.0, observe_wave_state="observer")
    try:
        actions = [np.array([0.1 * math.sin(0.3 * k * 0.04)]) for k in range(1500)]
        true_obs = _episode(true_env, actions, seed=5)[0][:, 5:]
        est_obs = _episode(est_env, actions, seed=5)[0][:, 5:]
    finally:
        true_env.close()
        est_env.close()
    assert true_obs.shape == est_obs.shape and np.all(est_obs[0] == 0.0)
    late = slice(len(true_obs) // 2, None)                       # the last 30 s
    err = np.linalg.norm(est_obs[late] - true_obs[late]) / np.linalg.norm(true_obs[late])
    early = np.linalg.norm(est_obs[:25] - true_obs[:25]) / np.linalg.norm(true_obs[:25])
    assert err < 0.1 and early > 0.5, (err, early)
