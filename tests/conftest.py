"""Shared fixtures: the paper's numbers, copied from the paper (eq. (32)) as test data, and the
firmware builds the firmware tests need."""

import numpy as np
import pytest

from firmware_builds import ardupilot_rover_or_skip, px4_dir_or_skip

#: Riccati solution printed as eq. (32).
PAPER_P = np.array([[6.5444, -13.9363, 3.1885, 0.2422],
                    [-13.9363, 79.6598, -56.8132, -10.5478],
                    [3.1885, -56.8132, 56.9366, 13.1293],
                    [0.2422, -10.5478, 13.1293, 5.2210]])
#: Sylvester solution printed as eq. (32), columns w = [v1, v2, v1', v2'].
PAPER_PBAR = np.array([[-1.2713, -0.6152, -11.2055, -5.4904],
                       [19.5865, 9.1021, 57.4458, 30.7596],
                       [-19.6954, -9.5852, -34.9479, -20.9735],
                       [-4.5788, -2.4965, -4.2104, -3.4488]])
PAPER_FREQS = np.array([0.6320, 1.0470])
PAPER_GAINS = np.array([12.0638, 16.0068])


@pytest.fixture
def paper_design():
    from odrc.design import design_odrc
    from odrc.model import printed_model
    from odrc.waves import exosystem

    F, H = exosystem(PAPER_FREQS, PAPER_GAINS)
    return design_odrc(printed_model("signed"), np.eye(4), 5.0, F, H)


def zigzag(angle: float, turn_sign: float):
    """Open-loop zig-zag logic for plant tests: rudder +-angle, switched when the unwrapped
    heading (times ``turn_sign``, the sign of the turn a positive rudder gives) passes +-angle."""
    state = {"s": 1.0}

    def logic(m):
        h = turn_sign * m.psi_unwrapped
        if state["s"] > 0 and h > angle:
            state["s"] = -1.0
        elif state["s"] < 0 and h < -angle:
            state["s"] = 1.0
        return state["s"] * angle
    return logic


def random_log_rows(n: int = 3001, seed: int = 4):
    """Rows for a recorder test: (t, the measurement columns, psi_ref, psi_i, rudder_cmd, Q, R),
    values over 15 decades so that any loss of bits between the record and the metrics shows."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.04
    cols = {k: rng.standard_normal(n) * 10.0 ** rng.integers(-12, 3, n) for k in
            ("x", "y", "z", "roll", "pitch", "psi", "u", "v", "r", "rudder", "wave_d", "current_n", "current_e",
             "w", "p", "q")}
    psi_ref = np.where(t > 50, 0.5, 0.0)
    psi_i = np.cumsum(rng.standard_normal(n)) * 1e-3
    rudder_cmd = np.clip(rng.standard_normal(n), -0.6, 0.6)
    return t, cols, psi_ref, psi_i, rudder_cmd, np.diag([1.0, 2.0, 3.0, 0.5]), 7.0


# -- the real firmware builds (tests/firmware_builds.py) -----------------------------------------
@pytest.fixture
def ardupilot_rover() -> str:
    """The path of ArduPilot's ardurover SITL binary; the test is skipped when it is not given."""
    return ardupilot_rover_or_skip()


@pytest.fixture
def px4_build() -> str:
    """PX4's SITL build folder; the test is skipped when it is not given."""
    return px4_dir_or_skip()
