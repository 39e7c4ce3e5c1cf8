"""The continuation core's searches and step controller (casmem.solvers.core), on functions with
known roots and extrema, and the event registry on a real scan.

Truths: closed-form roots and extrema; bisection's halving count; for the registered toy event,
a cold solve at the located value."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from casmem.solvers.core import events
from casmem.solvers.core.roots import Probe, RootStatus, bracket, extremum, failed, secant
from casmem.solvers.core.steps import StepController


def counted(f):
    """An evaluation callback of f that counts its calls and records every x asked."""
    calls = []

    def evaluate(x, search):
        calls.append(x)
        return Probe(x, f(x))
    return evaluate, calls


def ends(f, a, b):
    return Probe(a, f(a)), Probe(b, f(b))


def test_illinois_finds_an_exact_cube_root_in_few_evaluations():
    f = lambda x: x ** 3 - 2.0          # noqa: E731
    ev, calls = counted(f)
    r = bracket(ev, *ends(f, 0.0, 2.0), ftol=0.0, xtol=1e-14)
    assert r.converged and abs(r.x - 2 ** (1 / 3)) < 1e-13
    assert r.evaluations == len(calls) == len(r.probes) - 2
    assert r.evaluations <= 14                   # bisection needs 48 for this width
    assert r.a.f * r.b.f <= 0                    # still bracketed


def test_plain_regula_falsi_stalls_where_illinois_does_not():
    """A convex function keeps one end fixed under regula falsi; the Illinois weights move it."""
    f = lambda x: math.exp(8 * x) - 2.0   # noqa: E731
    ev, _ = counted(f)
    r = bracket(ev, *ends(f, 0.0, 1.0), ftol=1e-13, xtol=1e-15)
    assert r.converged and abs(r.x - math.log(2) / 8) < 1e-13 and r.evaluations <= 20


def test_bisection_halves_the_bracket_exactly():
    f = lambda x: x - 0.3               # noqa: E731
    ev, calls = counted(f)
    r = bracket(ev, *ends(f, 0.0, 1.0), method="bisect", xtol=2.0 ** -20, max_iter=100)
    assert r.converged and len(calls) == 20
    assert calls[:3] == [0.5, 0.25, 0.375]
    assert abs(r.b.x - r.a.x) <= 2.0 ** -20 and r.a.x <= 0.3 <= r.b.x


@settings(derandomize=True, database=None, max_examples=60, deadline=None)
@given(root=st.floats(-0.9, 0.9), scale=st.floats(0.1, 10.0), cubic=st.floats(0.0, 20.0))
def test_every_probe_stays_inside_the_bracket_and_the_root_is_found(root, scale, cubic):
    """Simple roots of scale (x - root)(1 + cubic (x - root)^2): found to the bracket width, every
    probe inside the bracket, the root inside the final one."""
    f = lambda x: scale * (x - root) * (1 + cubic * (x - root) ** 2)     # noqa: E731
    ev, calls = counted(f)
    r = bracket(ev, *ends(f, -1.0, 1.0), ftol=0.0, xtol=1e-12, max_iter=200)
    assert r.converged and r.evaluations <= 40
    assert all(-1.0 <= x <= 1.0 for x in calls)
    assert r.f == 0.0 or min(r.a.x, r.b.x) <= root <= max(r.a.x, r.b.x)
    assert abs(r.x - root) <= 1e-12


def test_a_flat_root_stays_bracketed_when_the_budget_runs_out():
    """(x - 0.3)^7: the Illinois weights need ~one halving per factor 2 of f, so 60 probes do
    not narrow the bracket to 1e-12; it still brackets the root and the best |f| is tiny."""
    f = lambda x: (x - 0.3) ** 7          # noqa: E731
    ev, _ = counted(f)
    r = bracket(ev, *ends(f, -1.0, 1.0), ftol=0.0, xtol=1e-12, max_iter=60)
    assert r.status is RootStatus.MAX_ITER and r.evaluations == 60
    assert min(r.a.x, r.b.x) <= 0.3 <= max(r.a.x, r.b.x) and abs(r.f) < 1e-18


def test_margin_keeps_the_probes_off_the_ends():
    f = lambda x: x ** 9 - 1e-9         # noqa: E731  (regula falsi would creep along the flat end)
    ev, calls = counted(f)
    a, b = ends(f, 0.0, 1.0)
    bracket(ev, a, b, margin=1e-3, max_iter=1)
    assert 1e-3 <= calls[0] <= 1 - 1e-3


def test_one_sided_root_comes_from_the_requested_side():
    """side -1: the answer is the end with f < 0, within ftol (a neck just below its threshold)."""
    f = lambda x: 1.0 - x * x           # noqa: E731  (positive below 1)
    ev, _ = counted(f)
    r = bracket(ev, *ends(f, 0.0, 3.0), ftol=1e-6, side=-1, max_iter=100)
    assert r.converged and r.f < 0 and abs(r.f) <= 1e-6 and r.best is r.b


def test_not_bracketed_and_failed_evaluations_are_data():
    f = lambda x: x * x + 1.0           # noqa: E731
    ev, calls = counted(f)
    r = bracket(ev, *ends(f, -1.0, 1.0))
    assert r.status is RootStatus.NOT_BRACKETED and not calls and r.evaluations == 0
    seen = []

    def fails_right(x, search):
        seen.append((search.a.x, search.b.x))
        return failed(x, "no solution") if x > 0.6 else Probe(x, x - 0.7)
    r = bracket(fails_right, Probe(0.0, -0.7), Probe(1.0, 0.3), method="bisect", max_iter=10)
    assert r.status is RootStatus.FAILED and r.probes[-1].data == "no solution"
    assert seen == [(0.0, 1.0), (0.5, 1.0)]              # the bracket passed to each evaluation


def test_an_evaluation_may_land_elsewhere():
    """A solve that stops short (a probe at another x) moves the bracket there."""
    f = lambda x: x - 0.3                # noqa: E731

    def short(x, search):
        x = search.a.x + 0.5 * (x - search.a.x)
        return Probe(x, f(x))
    r = bracket(short, *ends(f, 0.0, 1.0), method="bisect", xtol=1e-10, max_iter=200)
    assert r.converged and abs(r.x - 0.3) < 1e-9


def test_done_ends_the_search():
    f = lambda x: x - 0.3               # noqa: E731
    ev, calls = counted(f)
    r = bracket(ev, *ends(f, 0.0, 1.0), method="bisect", done=lambda a, b: b.x - a.x < 0.2, max_iter=100)
    assert r.converged and len(calls) == 3


def test_secant_converges_superlinearly_to_an_exact_root():
    f = lambda x: x * x - 2.0           # noqa: E731
    ev, calls = counted(f)
    r = secant(ev, 1.0, slope=2.0, ftol=1e-14)
    assert r.converged and abs(r.x - math.sqrt(2)) < 1e-14 and len(calls) <= 8
    assert r.slope == pytest.approx(2 * math.sqrt(2), rel=1e-6)
    ev, calls = counted(f)
    r2 = secant(ev, 1.0, x1=1.1, xtol=1e-13, f_loose=math.inf)     # a two-point start, a step test
    assert r2.converged and abs(r2.x - math.sqrt(2)) < 1e-12 and calls[:2] == [1.0, 1.1]


def test_secant_clamps_its_steps_and_retries_failures_halfway():
    f = lambda x: x - 10.0              # noqa: E731
    ev, calls = counted(f)
    r = secant(ev, 0.0, slope=1.0, ftol=1e-12, max_step=2.5)
    assert r.converged and np.all(np.abs(np.diff(calls)) <= 2.5 + 1e-15) and len(calls) == 5

    def fails_far(x, search):
        return failed(x) if x > 1.0 else Probe(x, x - 0.9)
    r = secant(fails_far, 0.0, slope=0.5, ftol=1e-12, retries=1)  # 0 -> 1.8 fails, retried at 0.9
    assert r.converged and r.x == pytest.approx(0.9) and [p.ok for p in r.probes] == [True, False, True]
    r = secant(fails_far, 0.0, slope=0.25, ftol=1e-12, retries=1)  # 3.6 and 1.8 both fail
    assert r.status is RootStatus.FAILED


def test_secant_stall_is_accepted_only_when_loose_enough():
    flat = lambda x: 1e-12              # noqa: E731  (a noise floor: no slope)
    ev, _ = counted(flat)
    assert secant(ev, 0.0, slope=0.0, ftol=1e-14).status is RootStatus.STALLED
    assert secant(ev, 0.0, slope=0.0, ftol=1e-14, f_loose=1e-10).converged
    start = Probe(3.0, 0.0)
    ev, calls = counted(flat)
    assert secant(ev, 3.0, start=start, slope=1.0, ftol=0.0).converged and not calls   # nothing to do


def test_extremum_of_a_parabola_in_one_vertex():
    f = lambda x: 3.0 + (x - 0.7) ** 2  # noqa: E731
    ev, calls = counted(f)
    r = extremum(ev, [Probe(x, f(x)) for x in (0.0, 0.5, 1.0)], xtol=1e-9)
    assert r.converged and abs(r.x - 0.7) < 1e-14 and abs(r.f - 3.0) < 1e-14 and len(calls) <= 2


def test_extremum_of_a_maximum_and_of_a_non_quadratic():
    f = lambda x: -math.cosh(x - 0.3)   # noqa: E731  (a maximum: sense from the first parabola)
    ev, _ = counted(f)
    r = extremum(ev, [Probe(x, f(x)) for x in (-1.0, 0.2, 1.0)], xtol=1e-8, max_iter=40)
    assert r.converged and abs(r.x - 0.3) < 1e-6 and abs(r.f + 1.0) < 1e-10
    assert min(p.x for p in r.trio) < 0.3 < max(p.x for p in r.trio)
    ev, calls = counted(lambda x: x)   # a line has no extremum
    assert not extremum(ev, [Probe(x, x) for x in (0.0, 0.5, 1.0)]).converged and not calls


def test_step_controller_grows_shrinks_and_counts():
    c = StepController(1.0, h_min=0.1, h_max=2.0, grow=1.5)
    c.accept()
    assert c.h == 1.5
    c.accept()
    assert c.h == 2.0                            # capped
    c.reject()
    c.reject()
    assert c.h == 0.5 and c.failures == 2 and c.rejections == 2 and not c.exhausted
    c.accept(grow=False)
    assert c.h == 0.5 and c.failures == 0 and c.rejections == 2
    c.reject(), c.reject(), c.reject()
    assert c.h == 0.0625 and c.exhausted         # below h_min
    c.reset(1.0)
    assert c.h == 1.0 and c.failures == 0


def test_step_controller_rejection_budget_and_sign():
    c = StepController(-4.0, max_rejections=2)   # a downward sub-step, halved at most twice
    for _ in range(2):
        c.reject()
        assert not c.exhausted
    c.reject()
    assert c.exhausted and c.h == -0.5
    d = StepController(-1.0, h_max=1.5, grow=2.0)
    d.accept()
    assert d.h == -1.5                           # the size is capped, the sign kept
    q = StepController(1.0, shrink=0.25)
    q.reject()
    assert q.h == 0.25


def test_step_controller_recall_caps_growth_below_a_refused_step():
    c = StepController(1.0, grow=1.5, recall=0.9, recall_growth=1.1)
    c.reject()                                   # refused at 1.0: later steps capped at 0.9
    assert c.h == 0.5
    c.accept()
    assert c.h == 0.75
    c.accept()
    assert abs(c.h - 0.9 * 1.1) < 1e-15          # the cap, risen once per step taken
    c.accept()
    assert abs(c.h - 0.9 * 1.1 ** 2) < 1e-15
    d = StepController(-1.0, grow=1.5, recall=0.9)
    d.reject(), d.accept(), d.accept()
    assert d.h < 0 and abs(d.h + 0.9 * 1.1) < 1e-15     # the sign kept
    e = StepController(1.0, grow=1.5)            # recall off: unchanged behaviour
    e.reject(), e.accept(), e.accept()
    assert e.h == 1.125


def test_a_registered_event_is_located_by_the_generic_rule(monkeypatch):
    """Adding an event is one class and one registration: a toy event (the tip curvature rises
    through a value) on a plain coat-growth scan, located between two steps by the bracketing
    root finder and logged; a cold solve at the located area has that tip curvature."""
    from conftest import make_scene
    from casmem.solvers.continuation import Continuation
    from casmem.solvers.scene_solver import SceneSolver
    H = 0.395                                    # dimensionless tip curvature (0.01975 1/nm)

    class TipCurvature(events.Event):
        name = "tip curvature"
        direction = 1
        search = {"method": "illinois", "ftol": 1e-10, "max_iter": 40}

        @classmethod
        def applies(cls, walk):
            return walk.method == "continuation"

        def value(self, point):
            return point.solution.tip_curvature - H

    monkeypatch.setitem(events.EVENTS, TipCurvature.name, TipCurvature)
    sc = make_scene(**{"membrane.tension": 0.002, "coat.area": 5000.0, "scan.parameter": "coat.area",
                       "scan.start": 5000.0, "scan.stop": 12000.0, "scan.steps": 4, "mesh.intervals": 60})
    cont = Continuation(sc, progress=False).run()
    h = [s.solution.tip_curvature for s in cont.steps]
    assert h[0] < H < h[-1] and cont.stop is None                  # not terminal: the scan went on
    (name, root), = cont.located
    assert name == "tip curvature" and root.converged
    i = next(i for i, x in enumerate(h) if x > H)
    assert cont.steps[i - 1].value < root.data.value < cont.steps[i].value
    at = sc.with_value("coat.area", root.data.value)
    cold = SceneSolver(at).solve(at)
    assert abs(cold.tip_curvature - H) < 1e-7


def test_signs_are_compared_without_underflow():
    """f values of 1e-164 (their product underflows to 0) still tell the sides apart."""
    root = 8.775821504919515e-164
    f = lambda x: x - root              # noqa: E731
    ev, _ = counted(f)
    r = bracket(ev, *ends(f, -1.0, 1.0), ftol=0.0, xtol=1e-300, max_iter=2000)
    assert min(r.a.x, r.b.x) <= root <= max(r.a.x, r.b.x)
    assert r.a.f < 0 < r.b.f or r.f == 0.0
    assert bracket(ev, Probe(0.0, -1e-170), Probe(1.0, -1e-170)).status is RootStatus.NOT_BRACKETED
