"""The paper's coat with a line tension at its edge (coat.line_tension, tau in pN), against
independent truths:

- tau = 0 with the line term built (a scan of tau starting at 0) is the solution without it, to
  rounding: the term is tau x (the edge node's radius), so its gradient is exactly zero;
- the envelope theorem at tau = 0: dE*/dtau = 2 pi r(a_edge) of the no-line-tension solution
  (E* the optimal total energy in pN nm, tau in pN, so dE*/dtau in nm), by a one-sided
  second-order difference of the optimal energy at tau = 0, h, 2h (no negative tau);
- the fold curve continued in (tau, coat area) (casmem.solvers.foldcurve with parameter
  coat.line_tension) against folds found by independent traces at fixed tau
  (casmem.solvers.trace, a walk in the held displacement that finds folds as changes of
  stability, as scripts/line_tension_folds.py samples them), and at tau = 0 against the tension
  fold curve's seed folds at the same lambda0.

The scene: configs/snapthrough-trace.yaml (lambda0 = 0.02 pN/nm, C0 = 0.02 1/nm, k = 320 pN nm,
patch radius 400 nm, the solver.accuracy mesh).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import casmem
from casmem.solvers import foldcurve as fcmod
from casmem.solvers.scene_solver import SceneSolver
from casmem.solvers.trace import Tracer
from casmem.transcription.structure import structure_of

CONFIG = str(Path(__file__).resolve().parents[1] / "configs" / "snapthrough-trace.yaml")
OPEN_COAT = 15000.0          # nm^2: the open branch at tau = 0 (its fold is at 20,084 nm^2)


def _solved(sc, warm=None):
    sol = SceneSolver(sc).solve(sc, warm)
    assert sol.converged, sol.message
    return sol


@pytest.fixture(scope="module")
def bare():
    sc = casmem.scene(CONFIG, {"coat.area": OPEN_COAT, "solver.tol": 1e-12})
    return sc, _solved(sc)


@pytest.fixture(scope="module")
def built():
    """tau = 0 with the line term built (a scan of tau from 0)."""
    sc = casmem.scene(CONFIG, {"coat.area": OPEN_COAT, "solver.tol": 1e-12, "scan.method": "continuation",
                               "scan.parameter": "coat.line_tension", "scan.start": 0.0, "scan.stop": 1.0})
    return sc, _solved(sc)


def test_tau_zero_is_the_solution_without_the_line_term(bare, built):
    sc, s0 = bare
    assert not structure_of(sc).line_tension
    sc1, s1 = built
    assert structure_of(sc1).line_tension and sc1.get("coat.line_tension") == 0.0
    assert s1.energies["line_tension"] == 0.0
    assert abs(s1.tip_curvature / s0.tip_curvature - 1) < 1e-12
    assert abs(s1.tip_height - s0.tip_height) < 1e-12 * abs(s0.tip_height)
    assert abs(s1.energies["total"] - s0.energies["total"]) < 1e-12 * abs(s0.energies["total"])


def test_de_dtau_at_zero_is_the_coat_edge_circumference(built):
    """dE*/dtau at tau = 0 from E*(0), E*(h), E*(2h) (h = 1e-3 pN; the second-order forward
    difference, error O(h^2)) against 2 pi r(a_edge) of the tau = 0 solution, r in nm (the
    radius of the coat edge's node, which the built line term measures; measured 1.7e-7)."""
    sc, s0 = built
    dim = sc.dimensionless()
    ss = SceneSolver(sc)
    h = 1e-3
    E = [s0.energies["total"] * dim.energy_unit_pN_nm]
    for tau in (h, 2 * h):          # on s0's mesh (the same nodes: no discretization change), warm from it
        p, _ = ss.parameters(sc.with_value("coat.line_tension", tau), nodes=s0.alpha_nodes)
        sol, reason, _ = ss.newton.step(s0, p)
        assert sol is not None, reason
        E.append(sol.energies["total"] * dim.energy_unit_pN_nm)
    dE_dtau = (-3 * E[0] + 4 * E[1] - E[2]) / (2 * h)        # pN nm per pN = nm
    r_e = s0.energies["coat_edge_radius"] * dim.R0          # nm
    assert r_e > 10.0
    assert dE_dtau == pytest.approx(2 * math.pi * r_e, rel=1e-6)


# ------------------------------------------------------------------ the fold curve in tau
def _traced_folds(tau: float) -> dict:
    """The two folds of an independent trace at fixed tau (coat area, H(0) by turn)."""
    sc = casmem.scene(CONFIG, {"coat.line_tension": tau, "scan.start": 8000.0, "scan.steps": 140})
    tr = Tracer(sc, progress=False).run()
    return {f.turn: f for f in tr.folds if f.kind == "traced"}


@pytest.fixture(scope="module")
def short_curve():
    """Both sides of the tau curve from the tau = 0 seed up to tau = 0.3 pN (the fold curve's
    stages 1, 3 and 4; at this tension there is no cusp at tau >= 0)."""
    return fcmod.fold_curve(casmem.scene(CONFIG), parameter="coat.line_tension", stop=0.3)


def test_the_tau_curve_has_no_cusp_above_the_tension_cusp(short_curve):
    """lambda0 = 0.02 pN/nm lies above the tension fold curve's cusp at tau = 0 (0.0123 pN/nm,
    docs/foldcurve.md), and a line tension only widens the snapthrough: going from the closed
    fold toward the cusp the curve leaves tau >= 0 (partial, no cusp), while both sides reach
    the stop, the folds moving to smaller coats as tau grows."""
    c = short_curve
    assert c.status == "partial" and c.cusp is None and "tau >= 0" in c.message, c.message
    assert c.parameter == "coat.line_tension" and c.open_boundary_tension_pN_per_nm is None
    for name in ("closed", "open"):
        side = sorted(c.side(name), key=lambda p: p.line_tension_pN)
        assert side[0].line_tension_pN == pytest.approx(0.0, abs=1e-4)
        assert side[-1].line_tension_pN == pytest.approx(0.3, abs=1e-8)
        assert all(p.tension_pN_per_nm == 0.02 for p in side)
        areas = [p.coat_area_nm2 for p in side]
        assert all(b < a for a, b in zip(areas, areas[1:]))


@pytest.mark.slow      # (~25-45 s: two traced S-curves under the error control)
def test_the_tau_curve_ends_agree_with_independent_traces(short_curve):
    """The curve's folds at tau = 0.3 pN (its located end points) against the traced folds at
    that tau; the traced folds (a secant on the held problem's stiffness) are accurate to ~1e-6
    in area (their error estimate), the curve's to its corrector's 1e-9."""
    ends = {name: max(short_curve.side(name), key=lambda p: p.line_tension_pN) for name in ("closed", "open")}
    traced = _traced_folds(0.3)
    for name, turn in (("closed", "minimum"), ("open", "maximum")):
        assert abs(ends[name].coat_area_nm2 / traced[turn].value - 1) < 2e-6, name
        assert abs(ends[name].tip_curvature_per_nm / traced[turn].tip_curvature_per_nm - 1) < 2e-5, name


@pytest.mark.slow      # (~25-45 s: two traced S-curves under the error control)
def test_at_tau_zero_the_curve_meets_the_tension_fold_curve():
    """The fold points of the tau curve at tau = 0 and of the tension curve at lambda0 = 0.02
    are the same two folds: each is a root of the stiffness in its own parameter at the traced
    fold's held displacement (tension fold curve, FoldContinuation in log lambda0)."""
    sc = casmem.scene(CONFIG)
    tr = Tracer(sc, progress=False)
    tr.run()
    folds = {f.turn: f for f in tr.folds if f.kind == "traced"}
    out = {}
    for key, value in (("membrane.tension", 0.02), ("coat.line_tension", 0.0)):
        run = fcmod._CurveRun.start(sc, key, 10, None)
        cont = fcmod.FoldContinuation(sc, "collar_pinch", parameter=key)
        near = fcmod.nearest_traced(tr.points, folds["minimum"], run.R0)
        _, seed = fcmod._seed_fold(cont, folds["minimum"], near, run)
        assert abs(cont.par.du(value, seed.param)) < 1e-4          # the seed: k = 0 at the traced z
        # the fold at exactly this value: the root in Z of k on the line of constant u
        out[key] = cont.fold_on_line(seed.z, cont.par.u(value), 1.0, 0.0, seed.value, seed.solution, seed.dF_dv)
    lam, tau = out["membrane.tension"], out["coat.line_tension"]
    assert lam.param == 0.02 and tau.param == 0.0
    # (Z itself is a flat root there: the area is stationary in Z along the line, so compare areas)
    assert abs(lam.value / tau.value - 1) < 1e-9
    assert abs(folds["minimum"].value / tau.value - 1) < 2e-6


def test_the_parameter_is_validated():
    with pytest.raises(casmem.ConfigError, match="parameter"):
        casmem.fold_curve(CONFIG, parameter="coat.area")
    with pytest.raises(casmem.ConfigError, match="stop"):
        casmem.fold_curve(CONFIG, parameter="membrane.tension", stop=1.0)
    with pytest.raises(casmem.ConfigError, match="stop"):
        casmem.fold_curve(CONFIG, parameter="coat.line_tension", stop=-1.0)
    with pytest.raises(ValueError, match="coat.line_tension"):
        fcmod.continued("membrane.pressure")


def test_the_continued_coordinates():
    lam, tau = fcmod.continued("membrane.tension"), fcmod.continued("coat.line_tension")
    assert lam.u(0.02) == math.log(0.02) and lam.value(lam.u(0.02)) == pytest.approx(0.02, rel=1e-15)
    assert lam.du(0.01, 0.02) == math.log(2.0)
    assert tau.u(0.0) == 0.0 and tau.value(tau.u(2.5)) == 2.5 and tau.du(1.0, 3.0) == 2.0
    assert np.allclose(tau.us([0.0, 1.0]), [0.0, 1.0 / fcmod.TAU_SCALE])


@pytest.mark.slow
def test_the_cusp_in_tau_is_the_tension_cusp_at_that_tau():
    """Below the tension cusp of tau = 0 (lambda0 = 0.012 < 0.0123 pN/nm) a line tension makes
    the snapthrough: the tau curve (seeded at tau = 0.3 pN) has its cusp at the smallest tau
    with folds, tau_c (measured 0.0929391 pN). The independent truth: the tension fold curve at
    fixed tau = tau_c (a continuation in log lambda0, seeded at 0.02 pN/nm) must have its cusp at
    lambda0 = 0.012 and the same coat area (measured 4e-11 and 2e-10)."""
    c = casmem.fold_curve(CONFIG, {"membrane.tension": 0.012, "coat.line_tension": 0.3, "scan.start": 5000.0},
                          parameter="coat.line_tension", stop=0.6)
    assert c.status == "ok" and c.cusp is not None, c.message
    tau_c = c.cusp.line_tension_pN
    assert 0.0 < tau_c < 0.3
    assert all(p.line_tension_pN > tau_c * (1 - 1e-9) for p in c.points)
    t = casmem.fold_curve(CONFIG, {"coat.line_tension": tau_c, "scan.start": 3000.0})
    assert t.cusp is not None, t.message
    assert abs(t.cusp.tension_pN_per_nm / 0.012 - 1) < 1e-8
    assert abs(t.cusp.coat_area_nm2 / c.cusp.coat_area_nm2 - 1) < 1e-7


def _held_fold_on_fixed_mesh(tau: float, point, z_fold: float, intervals: int, degree: int,
                             control: str = "collar_pinch", half_width: float = 3e-4) -> float:
    """The closed fold (a minimum of the coat area) as the minimum of v(Z) along the held
    curve on a fixed mesh (solver.accuracy null): bounded Brent in the held displacement Z
    (R0 units) over z_fold +- half_width, each v an F = 0 solve to round-off. No stiffness is
    used. (The collar-held curve is sharp there: v rises by ~0.1 nm^2 within 3e-4 R0.)"""
    from scipy.optimize import minimize_scalar
    from casmem.solvers.core.held import HeldSolver
    sc = casmem.scene(CONFIG, {"coat.line_tension": tau, "scan.start": 8000.0, "scan.steps": 140,
                               "mesh.intervals": intervals, "mesh.degree": degree, "solver.accuracy": None})
    held = HeldSolver(sc)
    pt = held.resolve(point, point.solution, None)
    assert pt is not None
    bank = {pt.zc: (pt.value, pt.solution, pt.dF_dv)}

    def v_at(z):
        v, s, slope = bank[min(bank, key=lambda q: abs(q - z))]
        eq = held.equilibrium(z, v, s, slope, control, ftol=0.0, rtol=1e-13)
        assert eq is not None, f"no held equilibrium at Z = {z}"
        bank[z] = (eq.value, eq.solution, eq.dF_dv)
        return eq.value
    opt = minimize_scalar(v_at, bounds=(z_fold - half_width, z_fold + half_width), method="bounded",
                          options={"xatol": 1e-9})
    return v_at(opt.x)


@pytest.mark.slow      # (~25 s: one traced S-curve under the error control)
def test_the_traced_closed_fold_at_1_5_pN_against_a_fixed_fine_mesh():
    """tau = 1.5 pN: the trace under the error control (a traced point near the open fold takes
    two refinement rounds; the second re-solve moved the coat area and lost the coat edge's mesh
    node: ValueError before the fix) finds the closed fold that the held problem's minimum of v(Z)
    on a fixed 320 x 6 mesh has (measured: 10,547.57372 nm^2 both, 4e-11 apart; the traces of
    issue21-tau put it at 10,548.4-10,548.5, 8.8e-5 off, moved there by the old fold estimate's
    held re-solve at the coarse fold's Z), within its own error estimate."""
    tau = 1.5
    sc = casmem.scene(CONFIG, {"coat.line_tension": tau, "scan.start": 8000.0, "scan.steps": 140})
    tr = Tracer(sc, progress=False)
    tr.run()
    fold = next(f for f in tr.folds if f.kind == "traced" and f.turn == "minimum")
    R0 = sc.dimensionless().R0
    point = fcmod.nearest_traced(tr.points, fold, R0)
    assert fold.held == "collar mean radius" and point.control == "collar_pinch"
    truth = _held_fold_on_fixed_mesh(tau, point, fold.held_displacement_nm / R0, 320, 6)
    rel = fold.value / truth - 1
    assert abs(rel) < 1e-8, (fold.value, truth)
    assert fold.value_error_estimate is not None and fold.value_error_estimate <= 1e-8
    assert abs(rel) <= 10 * fold.value_error_estimate + 1e-9, (rel, fold.value_error_estimate)
