"""The real firmware builds the firmware tests fly (``.ci/run`` points the variables at
../shared/firmware): each function returns the path, or skips the test, naming the variable,
when it is unset.  Also behind the ``px4_build`` and ``ardupilot_rover`` fixtures (conftest)."""

from __future__ import annotations

import os

import pytest

from hil.ardupilot_firmware import ENV_VAR as ARDUPILOT_VAR
from hil.px4_firmware import ENV_VAR as PX4_VAR


def _or_skip(var: str, what: str) -> str:
    path = os.environ.get(var)
    if not path:
        pytest.skip(f"{var} is not set: {what}")
    return path


def ardupilot_rover_or_skip() -> str:
    """``$ODRC_ARDUPILOT_ROVER``: the path of ArduPilot's ardurover SITL binary."""
    return _or_skip(ARDUPILOT_VAR, "the path of ArduPilot's ardurover SITL binary")


def px4_dir_or_skip() -> str:
    """``$ODRC_PX4_DIR``: PX4's SITL build folder."""
    return _or_skip(PX4_VAR, "PX4's SITL build folder (bin/px4 and etc/)")
