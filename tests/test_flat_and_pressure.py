"""Closed-form truths: the flat patch and the small-pressure (linear) deflection."""
import numpy as np
import pytest
from scipy.special import i0, i1

from conftest import solve


def test_flat_patch_is_exact():
    """C0 = 0: y = 0, H = 0, E = 0 and the tension field equals lambda0 everywhere."""
    sc, sol = solve(**{"coat.spontaneous_curvature": 0.0, "membrane.tension": 0.02,
                       "coat.area": 10000.0, "mesh.intervals": 60})
    assert np.max(np.abs(sol.y)) < 1e-12
    assert np.max(np.abs(sol.h)) < 1e-10
    assert abs(sol.energies["total"]) < 1e-12
    lam0 = sc.dimensionless().lam0
    assert np.allclose(sol.tension, lam0, rtol=1e-7, atol=0)
    # flat disk of area alpha_max: x_edge = sqrt(2 alpha_max)
    assert abs(sol.edge_radius - np.sqrt(2 * sc.dimensionless().alpha_max)) < 1e-10


def _linear_pressure_tip(p, lam, k, R):
    """Monge-gauge small-deflection solution of (k/2) lap^2 z - lam lap z = p on r < R,
    z(R) = z'(R) = 0 (from E = int k H^2 + lam/2 |grad z|^2 - p z dA): z(0)."""
    q = np.sqrt(2 * lam / k)
    B = p * R * q / (2 * lam * i1(q * R))
    return p * R ** 2 / (4 * lam) - B * (i0(q * R) - 1) / q ** 2


@pytest.mark.parametrize("p", [2e-7, -2e-7])
def test_small_pressure_matches_linear_theory_and_sign(p):
    """p > 0 pushes along +n (= +z on the flat patch): the patch bulges to z > 0."""
    lam, k, R = 0.02, 320.0, 200.0
    sc, sol = solve(**{"coat.spontaneous_curvature": 0.0, "membrane.tension": lam,
                       "membrane.pressure": p, "membrane.patch_radius": R,
                       "coat.area": 0.0, "mesh.intervals": 80})
    z_lin = _linear_pressure_tip(p, lam, k, R)
    z_tip = sol.tip_height * 20.0
    assert np.sign(z_tip) == np.sign(p)
    # nonlinear corrections are O(slope^2); slopes here are ~1e-3
    assert abs(z_tip - z_lin) < 1e-3 * abs(z_lin), (z_tip, z_lin)
