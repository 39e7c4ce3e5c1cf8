"""The pear branch at c0 = 0 (docs/vesicles.md, "The pear branch at c0 = 0"): there is none in
0.5 <= v < 1. The prolate stays a strict minimizer (no pitchfork for a pear to branch off), no
outside two-sphere limit exists at c0 = 0, and the pear families at fixed v live at c0 > 2.

Truths: the neck condition's closed form; Sylvester's inertia (a dense LDL^T count) against the
reduced Hessian's eigenvalues by symmetry (two independent computations of the same stability);
mesh convergence; the envelope theorem de/dc0 = -(m - c0/2) against finite differences of the
traced pear's energy; the traced pear's vanishing asymmetry against the located pitchfork.
"""
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from casmem.verify import closed_forms as cf  # noqa: E402


def test_two_spheres_at_c0_0_have_e_2_and_no_limit_shape():
    """At c0 = 0 the outside two-sphere limit (a pear's budded end) needs 1/r1 + 1/r2 = 0: the
    smallest 1/r1 + 1/r2 over the two spheres of area 4 pi R0^2 is 2 sqrt 2 (equal spheres), so
    there is none, and limit_shape_from_c0 refuses c0 = 0. The two spheres themselves cost e = 2
    (each sphere 4 pi k, i.e. 8 pi kappa, whatever its radius)."""
    vs = np.linspace(cf.SYMMETRIC_LIMIT_V, 1.0 - 1e-9, 41)
    for v in vs:
        r1, r2 = cf.two_sphere_radii(float(v))
        assert r1 ** 2 + r2 ** 2 == pytest.approx(1.0, abs=1e-13)
        assert 1 / r1 + 1 / r2 >= 2 * math.sqrt(2) - 1e-9
        e2 = sum(cf.sphere_energy(r, 1.0, 0.0) for r in (r1, r2)) / (4 * math.pi)
        assert e2 == pytest.approx(2.0, abs=1e-13)
        assert cf.two_sphere_energy(r1, r2, 0.0) == pytest.approx(2.0, abs=1e-13)
    with pytest.raises(ValueError):
        cf.limit_shape_from_c0(0.0)


def _prolate(v, c0, intervals):
    from vesicle_sbl_lines import vesicle_scene
    from casmem.solvers.scene_solver import SceneSolver
    sc = vesicle_scene(v, c0, "prolate", intervals)
    return sc, SceneSolver(sc).solve(sc)


def test_the_c0_0_prolate_is_a_strict_minimizer_by_both_counts_and_its_softest_modes_converge():
    """The prolate at c0 = 0, v = 0.75 (a waist, below the prolate/oblate crossing's 0.65 it is
    metastable): the dense inertia counts no unstable mode, the reduced Hessian's smallest
    eigenvalues of both symmetries are positive, and N lambda agrees on 24 and 48 intervals."""
    from casmem.solvers.stability import free_inertia
    from casmem.solvers.vesicle_stability import softest_modes
    soft = {}
    for n in (24, 48):
        sc, sol = _prolate(0.75, 0.0, n)
        assert sol.converged, sol.message
        assert free_inertia(sc, sol).unstable_modes == 0
        soft[n] = softest_modes(sol, k=2)
        assert soft[n]["antisymmetric"][0] > 0.3 and soft[n]["symmetric"][0] > 1.0
    for kind in ("symmetric", "antisymmetric"):
        assert soft[48][kind] == pytest.approx(soft[24][kind], rel=0.02)


@pytest.mark.slow
def test_softest_antisymmetric_mode_changes_sign_where_prolate_1_loses_stability():
    """At c0 = 3 prolate-1 loses its stability to the pear at v ~ 0.7526 (stability_loss: det K's
    sign and the KKT matrix's eigenvalue nearest zero). The reduced Hessian on antisymmetric
    perturbations, a separate computation, is positive 2e-3 above and negative 2e-3 below, the
    symmetric one positive on both sides, and the dense inertia counts 0 and 1 unstable modes."""
    import casmem
    from vesicle_sbl_lines import V, vesicle_scene
    from casmem.solvers.scene_solver import SceneSolver
    from casmem.solvers.stability import free_inertia
    from casmem.solvers.vesicle_stability import softest_modes, stability_loss
    sc = vesicle_scene(0.99, 3.0, "prolate", 60)
    L = stability_loss(sc, V, casmem.solve(sc.cfg).solution, -0.01, 0.6)
    solver = SceneSolver(sc)
    for dv, unstable in ((2e-3, 0), (-2e-3, 1)):
        s = sc.with_value(V, L.value + dv)
        p, _ = solver.parameters(s, nodes=L.solution.alpha_nodes)
        sol = solver.ipopt.solve(p, L.solution.w, L.solution.lam_g, L.solution.lam_x)
        assert sol.converged
        modes = softest_modes(sol, k=1)
        assert free_inertia(s, sol).unstable_modes == unstable
        assert (modes["antisymmetric"][0] < 0) == bool(unstable)
        assert modes["symmetric"][0] > 0


@pytest.mark.slow
def test_pear_family_at_v_075_lives_far_above_c0_0_and_meets_the_located_pitchfork():
    """The pear at v = 0.75, c0 = 2.4 traced in c0 towards 0 (160 intervals, the area difference
    held): it turns at a lowest c0 above 2 (its fold), its unstable part lies above the prolate's
    energy at the same c0 (the trace's own prolate rows after it rejoins), its energy obeys
    de/dc0 = -(m - c0/2) (the envelope theorem, finite differences along the rows), and its
    squared pole-curvature gap, linear in c0 near a pitchfork, vanishes where stability_loss in c0
    locates prolate-1's pitchfork (on 120 and 240 intervals, which agree)."""
    import vesicle_pear_c0_0 as P
    fam = P.pear_family(0.75, 2.4)
    rows = fam["rows"]
    asym = [r for r in rows if r["asymmetry"] > 1e-4]
    sym = [r for r in rows if r["asymmetry"] <= 1e-4]
    lo = P.lowest_pear_c0(fam)
    assert lo is not None and 2.0 < lo < 2.4
    # the fold (a stiffness root between rows 0.02 apart in m) lies just below the lowest row
    assert 0.0 <= min(r["c0"] for r in asym) - lo < 0.01
    # the unstable pear above the prolate at the same c0
    cs, es = zip(*sorted((r["c0"], r["e"]) for r in sym))
    unstable = [r for r in asym if r["branch"] == "unstable" and cs[0] < r["c0"] < cs[-1]]
    assert len(unstable) > 5
    from scipy.interpolate import CubicSpline
    e_prolate = CubicSpline(cs, es)        # rows 0.1 apart in c0: a linear interpolant is 6e-4 off
    for r in unstable:
        assert r["e"] > e_prolate(r["c0"])
    # envelope theorem along consecutive rows of the same branch
    checked = 0
    for a, b in zip(asym, asym[1:]):
        if a["branch"] == b["branch"] and abs(b["c0"] - a["c0"]) > 1e-3:
            slope = (b["e"] - a["e"]) / (b["c0"] - a["c0"])
            mid = -(0.5 * (a["m"] + b["m"]) - 0.25 * (a["c0"] + b["c0"]))
            assert slope == pytest.approx(mid, abs=5e-3 + 0.05 * abs(b["c0"] - a["c0"]))
            checked += 1
    assert checked > 10
    # the pitchfork: located on two meshes, and the trace's asymmetry vanishing there
    forks = [P.pitchfork_in_c0(0.75, n)["c0"] for n in (120, 240)]
    assert forks[0] == pytest.approx(forks[1], abs=1e-6)
    a, b = asym[-2], asym[-1]
    ga, gb = a["asymmetry"] ** 2, b["asymmetry"] ** 2
    c_zero = b["c0"] + gb * (b["c0"] - a["c0"]) / (ga - gb)
    assert c_zero == pytest.approx(forks[0], abs=2e-3)
    assert lo < forks[0]
