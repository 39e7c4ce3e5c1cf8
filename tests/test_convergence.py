"""Mesh convergence: observed order of H(0), y(0) and E against a fine-mesh reference."""
import numpy as np
import pytest

from conftest import solve

SCENE = {"membrane.tension": 0.02, "coat.area": 10000.0, "coat.spontaneous_curvature": 0.02}


def _observables(n, degree):
    _, sol = solve(**SCENE, **{"mesh.intervals": n, "mesh.degree": degree})
    return np.array([sol.tip_curvature, sol.tip_height, sol.energies["total"]])


@pytest.mark.parametrize("degree,meshes,min_order", [(2, (40, 80), 1.7), (4, (20, 40), 3.0)])
def test_observed_order(degree, meshes, min_order):
    """Radau degree 2 is second order in H(0); degree 4 at least third (measured 4-9)."""
    ref = _observables(640, 4)
    coarse, fine = (_observables(n, degree) for n in meshes)
    e1, e2 = np.abs(coarse - ref), np.abs(fine - ref)
    order = np.log2(e1 / e2)
    assert np.all(e2 < e1), (e1, e2)
    assert np.all(order > min_order), order


def test_default_mesh_is_accurate():
    """The default mesh meets the 5e-4 relative tip-curvature promise with a wide margin."""
    _, sol = solve(**SCENE)
    ref = _observables(640, 4)
    assert abs(sol.tip_curvature - ref[0]) < 1e-6 * abs(ref[0])
