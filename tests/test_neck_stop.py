"""The neck stop on coarse scans, and past closure (issue 13).

Truth for the 5 nm crossing: a plain, fine continuation without the stop rule, its neck radius
interpolated (cubic, in the coat area, on 50 nm^2 steps) between the steps that bracket 5 nm. The stop rule's own
refinement (regula falsi on sub-steps) is not used by it.

The coarse grids land on the crossing under the error control (the default; the fine scan
too). The failures past closure are checked on the fixed 120 x 4 mesh they were measured on
(solver.accuracy null, FIXED: they are not about accuracy, and the control's larger meshes make
each failed IPOPT solve past closure ~5x dearer). (On that fixed mesh the 2-step grid to 31,416
nm^2 lands on a spurious 4.997 nm neck at 28,605 nm^2, flagged closing: its landing bracket
holds a jump to another discrete minimum; under the control it lands on the crossing.)
"""
import numpy as np
import pytest
from pathlib import Path

import casmem
from casmem.result import StopReason

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "coat-growth-low-tension.yaml"
FIXED = {"solver.accuracy": None}
NO_STOP = {"scan.stop_when.neck_radius_below": None}


@pytest.fixture(scope="module")
def crossing():
    run = casmem.scan(CONFIG, set=dict(NO_STOP, **{"scan.start": 500.0, "scan.stop": 29000.0, "scan.steps": 571}))
    a = np.array([e.value for e in run.equilibria if e.success and e.neck_radius_nm is not None])
    n = np.array([e.neck_radius_nm for e in run.equilibria if e.success and e.neck_radius_nm is not None])
    i = int(np.argmax(n < 5.0))
    assert i >= 2 and n[i - 1] > 5.0, "the fine scan does not bracket the 5 nm neck"
    sl = slice(i - 2, i + 2)
    coef = np.polyfit(a[sl] - a[i], n[sl] - 5.0, 3)              # 50 nm^2 steps: converged to ~0.02 nm^2
    roots = [r.real for r in np.roots(coef) if abs(r.imag) < 1e-9 and a[i - 1] - a[i] <= r.real <= 0]
    assert len(roots) == 1
    return a[i] + roots[0]


# (4 steps to 40,000 nm^2: ~26 s alone under the error control, its sub-steps past closure failing
# on the 320 x 6 mesh the control refined to near the neck: slow)
@pytest.mark.parametrize("steps, stop", [(3, 30000.0), pytest.param(4, 40000.0, marks=pytest.mark.slow),
                                         (2, 31416.0)])
def test_coarse_scans_stop_on_the_5_nm_neck(crossing, steps, stop):
    """The coarsest scans used to report the overshooting step (a 1-2 nm neck) or to fail past
    the crossing; every grid now lands on it."""
    area = crossing
    run = casmem.scan(CONFIG, set={"scan.steps": steps, "scan.stop": stop})
    assert run.status == "stopped" and run.stop.reason is StopReason.NECK
    last = run.equilibria[-1]
    assert last.success
    assert abs(last.neck_radius_nm - 5.0) < 2e-4                   # the stop's tolerance, 1e-4 nm
    # the fine scan's crossing, to 1e-5: each path places its own meshes (measured: 3, 2 and
    # 4 steps give 28,616.82, .80, .66 nm^2; the fine scan 28,616.82), the neck moves
    # 3.5e-3 nm per nm^2 here
    assert abs(last.value / area - 1) < 1e-5, (last.value, area)
    assert not run.folds                                           # this scene has no fold


def test_past_closure_no_fold_and_every_row_flagged():
    """Without the stop rule a 6-step scan to 31,416 nm^2 (4 pi / C0^2, the closed bud) steps
    past the neck's closure: there is no equilibrium of the model there (no self-contact). That
    is a failure with its reason, not a fold (it used to record a bracketed fold and spend ~35 s
    tracing it)."""
    run = casmem.scan(CONFIG, set=dict(NO_STOP, **FIXED, **{"scan.steps": 6, "scan.stop": 31416.0}))
    assert not run.folds
    last = run.rows[-1]
    assert last["status"] == "failed" and "closing" in last["flag"].split()
    assert "no self-contact" in last["message"] and "neck_radius_below" in last["message"]


def test_coarse_step_onto_a_nearly_closed_neck_is_flagged_unresolved():
    """3 steps to 31,416 nm^2 land on a 1.4 nm neck. The solution is a strict minimum of the
    120-interval NLP, but on 240 intervals the re-solve from it finds nothing: the row says so
    ('unresolved'): a discrete minimum, not an equilibrium of the model. On the fixed 120 x 4 mesh
    (FIXED): under the error control (degree 6) the same step fails as closing."""
    run = casmem.scan(CONFIG, set=dict(NO_STOP, **FIXED, **{"scan.steps": 3, "scan.stop": 31416.0}))
    last = run.rows[-1]
    assert last["status"] == "ok" and "unresolved" in last["flag"].split()
    assert "on 240 intervals" in last["message"]
    assert float(last["neck_radius_nm"]) < 2.0


def test_the_landing_check_refines_twice_the_steps_own_mesh(monkeypatch):
    """The landing check re-solves a narrow-necked step on twice *its* intervals: under the error
    control the step can sit on a larger mesh than mesh.intervals' start (twice that was coarser
    than the step: a 1,536-interval pear's 1.2 nm neck stop was re-solved on 240 and flagged
    'unresolved'); at the largest mesh it is not re-solved."""
    from types import SimpleNamespace
    from casmem.solvers import continuation as cm
    seen = []

    class Refined:                                 # the re-solve: its mesh recorded, same neck
        def __init__(self, sc):
            seen.append(sc.get("mesh.intervals"))

        def solve(self, sc, c):
            return c
    sol = casmem.solve(CONFIG, set=dict(FIXED, **{"coat.area": 20000.0, "mesh.intervals": 160})).solution
    monkeypatch.setattr(cm, "SceneSolver", Refined)
    stub = SimpleNamespace(scene_at=lambda v: casmem.scene(CONFIG, set={"mesh.intervals": 40}),
                           check_interrupt=lambda: None, R0=20.0)
    rows, n2, _ = cm.Continuation._refined_landings(stub, 20000.0, [("this step", sol)], lambda s: 0.0, 0.0)
    assert seen == [320] and n2 == 320 and not rows[0].unresolved
    big = SimpleNamespace(structure=SimpleNamespace(intervals=cm.MAX_INTERVALS), neck_radius=sol.neck_radius)
    rows, _, _ = cm.Continuation._refined_landings(stub, 20000.0, [("this step", big)], lambda s: 0.0, 0.0)
    assert seen == [320] and not rows[0].unresolved and "not re-solved" in rows[0].refined
