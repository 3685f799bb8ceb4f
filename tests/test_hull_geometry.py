"""The hull's spheroid: neutral buoyancy, sections, added masses (odrc.hull_geometry).

Lamb's k-factors against his table are checked in tests/test_six_dof.py.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from odrc.errors import ConfigError
from odrc.hull_geometry import Spheroid, lamb_coefficients, neutral_spheroid, spheroid_added_mass
from odrc.model import HULL_LENGTH_M, HULL_MASS_KG, RHO_SEAWATER_KG_M3


def test_neutral_spheroid_displaces_the_hull_mass():
    s = neutral_spheroid()
    assert s.length_m == pytest.approx(HULL_LENGTH_M, rel=1e-15)
    assert RHO_SEAWATER_KG_M3 * s.volume_m3 == pytest.approx(HULL_MASS_KG, rel=1e-13)
    assert s.a / s.b == pytest.approx(3.848, abs=1e-3)


def test_sections_integrate_to_the_volume_and_close_at_the_ends():
    s = neutral_spheroid()
    vol, _ = quad(lambda x: float(s.section_area(x)), -s.a, s.a)
    assert vol == pytest.approx(s.volume_m3, rel=1e-10)
    assert s.radius([-s.a, 0.0, s.a]).tolist() == [0.0, s.b, 0.0]
    # second moment of the section areas: V a^2 / 5 (used by the slender-body yaw moment)
    m2, _ = quad(lambda x: float(s.section_area(x)) * x * x, -s.a, s.a)
    assert m2 == pytest.approx(s.volume_m3 * s.a**2 / 5.0, rel=1e-10)


def test_added_mass_tends_to_the_slender_limit_and_orders_as_lamb():
    long = lamb_coefficients(Spheroid(100.0, 1.0))
    assert long.k1 < 1e-3 and long.k2 == pytest.approx(1.0, abs=1e-3) and long.k_rot == pytest.approx(1.0, abs=3e-3)
    near_sphere = lamb_coefficients(Spheroid(1.0 + 1e-4, 1.0))
    assert near_sphere.k1 == pytest.approx(0.5, abs=1e-3) and near_sphere.k2 == pytest.approx(0.5, abs=1e-3)
    A = spheroid_added_mass(neutral_spheroid())
    assert A.shape == (6,) and A[3] == 0.0 and A[1] == A[2] and A[4] == A[5]
    assert 0 < A[0] < A[1] < HULL_MASS_KG


@pytest.mark.parametrize("a, b", [(1.0, 1.0), (1.0, 2.0), (math.nan, 1.0), (1.0, 0.0)])
def test_bad_semi_axes_are_refused_with_the_range(a, b):
    with pytest.raises(ConfigError, match="expected a > b > 0"):
        Spheroid(a, b)
