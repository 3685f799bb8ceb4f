"""odrc.current: conventions, determinism, Gauss-Markov statistics, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from odrc.current import Current, CurrentConfig
from odrc.errors import ConfigError


def test_direction_convention_is_flow_to_ned():
    assert Current(CurrentConfig(1.0, 0.0)).velocity() == pytest.approx((1.0, 0.0))       # to north
    assert Current(CurrentConfig(1.0, math.pi / 2)).velocity() == pytest.approx((0.0, 1.0))  # to east
    assert Current(CurrentConfig(0.5, math.pi)).velocity() == pytest.approx((-0.5, 0.0))


def test_constant_current_does_not_change():
    c = Current(CurrentConfig(0.7, 1.0))
    v0 = c.velocity()
    for _ in range(100):
        assert c.step(0.004) == v0
    assert c.time_s == pytest.approx(0.4)


def test_seeded_process_is_deterministic_and_seed_dependent():
    cfg = CurrentConfig(0.5, 0.3, speed_std_m_s=0.1, direction_std_rad=0.2, time_constant_s=10.0, seed=42)
    a = [Current(cfg).step(0.1) for _ in range(1)]
    c1, c2 = Current(cfg), Current(cfg)
    s1 = np.array([c1.step(0.1) for _ in range(2000)])
    s2 = np.array([c2.step(0.1) for _ in range(2000)])
    assert np.array_equal(s1, s2) and a[0] == tuple(s1[0])
    c3 = Current(CurrentConfig(0.5, 0.3, speed_std_m_s=0.1, direction_std_rad=0.2, time_constant_s=10.0, seed=43))
    s3 = np.array([c3.step(0.1) for _ in range(2000)])
    assert not np.allclose(s1, s3)


def test_gauss_markov_stationary_statistics():
    """Mean, std and lag-tau autocorrelation e^-1 of the speed (exact discretisation)."""
    tau, std, dt, n = 5.0, 0.2, 0.5, 200_000
    c = Current(CurrentConfig(1.0, 0.0, speed_std_m_s=std, time_constant_s=tau, seed=1))
    s = np.array([c.step(dt) and c.speed_m_s for _ in range(n)])
    assert s.mean() == pytest.approx(1.0, abs=0.01)
    assert s.std() == pytest.approx(std, rel=0.03)
    lag = int(tau / dt)
    x = s - s.mean()
    rho = float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))
    assert rho == pytest.approx(math.exp(-1.0), abs=0.03)
    assert c.direction_rad == 0.0  # direction std 0: constant


@pytest.mark.parametrize("kwargs, field", [
    ({"speed_m_s": -1.0}, "current.speed_m_s"),
    ({"speed_std_m_s": -0.1}, "current.speed_std_m_s"),
    ({"time_constant_s": 0.0}, "current.time_constant_s"),
    ({"direction_rad": float("nan")}, "current.direction_rad"),
    ({"seed": -3}, "current.seed"),
])
def test_bad_config_is_a_one_line_config_error(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        CurrentConfig(**kwargs)
    msg = str(exc.value)
    assert msg.startswith(field) and "\n" not in msg and "expected" in msg


def test_step_rejects_non_positive_dt():
    with pytest.raises(ConfigError, match="dt"):
        Current().step(0.0)
