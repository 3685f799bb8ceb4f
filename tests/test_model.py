import numpy as np
import pytest

from odrc.errors import ConfigError
from odrc.model import (TABLE2_COEFFICIENTS, coefficient_matrices, coefficient_model, default_yaw_inertia,
                        printed_model)


def test_coefficient_model_matrices_equal_T_inverse_products():
    # Independent build of T, A1, B1 from eq. (3)/(6), written out term by term here.
    c = TABLE2_COEFFICIENTS
    m, L, rho, u0 = 6783.1, 5.72, 1025.0, 2.0
    Iz = m * (0.25 * L) ** 2
    h = 0.5 * rho
    T = np.array([[m - h * L**3 * c["Yvdot"], -h * L**4 * c["Yrdot"]],
                  [-h * L**4 * c["Nvdot"], Iz - h * L**5 * c["Nrdot"]]])
    A1 = np.array([[h * L**2 * c["Yuv"] * u0, h * L**3 * c["Yur"] * u0 - m * u0],
                   [h * L**3 * c["Nuv"] * u0, h * L**4 * c["Nur"] * u0]])
    B1 = np.array([h * L**2 * c["Yd"] * u0**2, h * L**3 * c["Nd"] * u0**2])
    model = coefficient_model(u0)
    np.testing.assert_allclose(model.A[:2, :2], np.linalg.solve(T, A1), rtol=1e-12)
    np.testing.assert_allclose(model.B[:2], np.linalg.solve(T, B1), rtol=1e-12)
    np.testing.assert_allclose(model.D[:2], np.linalg.solve(T, np.ones(2)), rtol=1e-12)
    np.testing.assert_allclose(model.T, T, rtol=1e-12)
    assert not np.allclose(T, T.T)  # the paper's T is not symmetric
    # The kinematic rows of (6): psi_e' = -r, psi_I' = psi_e.
    np.testing.assert_array_equal(model.A[2:], [[0, -1, 0, 0], [0, 0, 1, 0]])


def test_coefficient_model_nonlinear_term_is_T_inverse_of_moduli():
    model = coefficient_model(2.0)
    mats = coefficient_matrices(2.0)
    v, r = -0.3, 0.12
    h, L = 0.5 * 1025.0, 5.72
    c = TABLE2_COEFFICIENTS
    nY = h * L**4 * c["Yrr"] * r * abs(r) + h * L**2 * c["Yvv"] * v * abs(v)
    nN = h * L**5 * c["Nrr"] * r * abs(r) + h * L**3 * c["Nvv"] * v * abs(v)
    np.testing.assert_allclose(model.f(np.array([v, r, 0.4, 1.0]))[:2], np.linalg.solve(mats.T, [nY, nN]),
                               rtol=1e-12)


def test_printed_model_is_eq_30():
    m = printed_model("squares")
    np.testing.assert_array_equal(m.A[:2, :2], [[-0.1966, -1.1472], [-0.0780, -0.6558]])
    np.testing.assert_array_equal(m.B, [0.1962, 0.2165, 0, 0])
    np.testing.assert_array_equal(m.D, [0.0002, 0.0273, 0, 0])
    x1, x2 = 0.3, -0.2
    f = m.f(np.array([x1, x2, 1.0, 2.0]))
    assert f[0] == pytest.approx(-1.6977 * x1**2 + 2.4396 * x2**2 - 2.6767 * x1 * x2)
    assert f[1] == pytest.approx(0.0458 * x1**2 - 0.5541 * x2**2 - 0.0365 * x1 * x2)
    assert f[2] == f[3] == 0.0


def test_signed_reading_keeps_signs_of_the_moduli():
    sq, sg = printed_model("squares"), printed_model("signed")
    x = np.array([-0.3, -0.2, 0.0, 0.0])
    assert sg.f(x)[0] == pytest.approx(-1.6977 * 0.3 * -0.3 + 2.4396 * -0.2 * 0.2 - 2.6767 * -0.3 * 0.2)
    # the readings agree in the first quadrant and differ elsewhere
    np.testing.assert_allclose(sq.f(np.abs(x)), sg.f(np.abs(x)))
    assert not np.allclose(sq.f(x), sg.f(x))


@pytest.mark.parametrize("reading", ["signed", "squares"])
@pytest.mark.parametrize("maker", [printed_model, lambda reading: coefficient_model(2.0, reading=reading)])
def test_jacobian_matches_finite_differences(maker, reading):
    model = maker(reading=reading)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(scale=0.5, size=4)
        J = model.f_x(x)
        eps = 1e-6
        fd = np.column_stack([(model.f(x + eps * e) - model.f(x - eps * e)) / (2 * eps) for e in np.eye(4)])
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_vectorised_f_equals_pointwise():
    model = printed_model("signed")
    X = np.random.default_rng(0).normal(size=(50, 4))
    np.testing.assert_allclose(model.f(X), np.array([model.f(x) for x in X]))
    np.testing.assert_allclose(model.f_x(X), np.array([model.f_x(x) for x in X]))


def test_yaw_inertia_choice_is_between_uniform_bounds():
    m, L = 6783.1, 5.72
    V = m / 1025.0
    b = np.sqrt(V / (4 / 3 * np.pi * L / 2))
    spheroid = m * ((L / 2) ** 2 + b**2) / 5
    R = np.sqrt(V / (np.pi * L))
    cylinder = m * (L**2 / 12 + R**2 / 4)
    assert spheroid < default_yaw_inertia() < cylinder
    assert default_yaw_inertia() == pytest.approx(13870.8, abs=0.5)


def test_bad_reading_is_refused_with_one_line():
    with pytest.raises(ConfigError, match=r"reading = 'cubes': expected one of signed, squares"):
        printed_model("cubes")


def test_missing_coefficient_is_named():
    c = dict(TABLE2_COEFFICIENTS)
    del c["Nd"]
    with pytest.raises(ConfigError, match="missing Nd"):
        coefficient_model(2.0, c)


@pytest.mark.parametrize("reading", ["signed", "squares"])
def test_costate_product_equals_jacobian_transpose(reading):
    model = coefficient_model(2.0, reading=reading)
    rng = np.random.default_rng(7)
    X, Lam = rng.normal(size=(30, 4)), rng.normal(size=(30, 4))
    np.testing.assert_allclose(model.f_x_transpose_times(X, Lam),
                               np.einsum("nji,nj->ni", model.f_x(X), Lam), rtol=1e-12, atol=1e-15)
