"""The discrete physics of one material interval, written once for both transcriptions.

Material interval i carries the node areas alpha_i < alpha_{i+1}, its arc length ds, x, y, psi
at its d Radau points (X, Y, Psi) and psi at its start (docs/transcription.md). From these
`IntervalModel` gives

    alpha_j = alpha_i + ds sum_k A_jk x_k          the material area (alpha' = x; A: Radau integration)
    psi'_j  = sum_k D_jk psi_k / ds                 (the psi polynomial, its start value included)
    h_j     = (psi'_j + sin psi_j / x_j) / 2
    S_j = coat_switch(alpha_j), c_j = C0 S_j, k_j   (casmem.model.physics)
    int f dalpha = ds sum_j w_j f_j x_j             (`integrate`: the Radau quadrature, dalpha = x ds)

the measure of every energy term of casmem.model.energy.REGISTRY (its integral over the
interval, or its value at a node), the area-constraint residual ds w.x - (alpha_{i+1} - alpha_i),
the load's parts (num, den) (casmem.model.loads) and psi' at the interval's start (H(0) in
interval 0).

CasADi operations only, valid for SX and MX alike, one row per interval: X, Y, Psi are (n, d)
and the per-interval inputs (n, 1). casmem.transcription.nlp.Problem applies it to all N
intervals at once (MX, n = N), the condensed form's stage function (casmem.transcription.
condensed) to one (SX, n = 1). Parameters are read through par(name), the symbol of an entry
of casmem.transcription.parameters.TABLE.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import casadi as ca

from .collocation import radau
from .structure import Structure
from ..model import energy
from ..model.loads import ALL_LOADS
from ..model.physics import coat_switch, rigidity, spontaneous_curvature


@dataclass(frozen=True)
class Fields:
    """The pointwise fields at the Radau points of n intervals, each (n, d) (k may be 1.0)."""
    x: object
    y: object
    psi: object
    dpsi: object        # psi'
    h: object
    alpha: object
    coat: object        # the coat switch S(alpha)
    c: object
    k: object
    ds: object          # the interval lengths, (n, 1)
    dsm: object         # the same repeated at each point, (n, d)


@dataclass(frozen=True)
class Node:
    """The fields at one material node (an interval's end): what node terms read."""
    x: object
    y: object
    alpha: object


class IntervalModel:
    """The Radau quantities of the intervals of one structure (module docstring)."""

    def __init__(self, structure: Structure):
        self.structure = st = structure
        self.d = st.degree
        _, D, Dfull, A, w = radau(st.degree)
        self._AT, self._DT, self._w, self._D0 = ca.DM(A.T), ca.DM(D.T), ca.DM(w), ca.DM(Dfull[0, :])
        self.load = ALL_LOADS[st.load] if st.load is not None else None
        self.cost_terms = tuple(t for t in energy.REGISTRY if t.cost and st.has(t.needs))

    # ---- fields and quadrature ----------------------------------------------------------------
    def fields(self, X, Y, Psi, psi_start, ds, alpha_start, par: Callable, frame=None) -> Fields:
        """frame: None, or (offset, sign), (n, 1) each: the area measured from the first pole is
        offset + sign alpha (a vesicle's second half runs from the second pole, in its own frame:
        casmem.transcription.vesicle); the coat, C and k, and Fields.alpha, are in that area."""
        d = self.d
        dsm = ca.repmat(ds, 1, d)
        alpha = ca.repmat(alpha_start, 1, d) + dsm * ca.mtimes(X, self._AT)
        if frame is not None:
            alpha = ca.repmat(frame[0], 1, d) + ca.repmat(frame[1], 1, d) * alpha
        dpsi = ca.mtimes(ca.horzcat(psi_start, Psi), self._DT) / dsm
        h = 0.5 * (dpsi + ca.sin(Psi) / X)
        coat = coat_switch(alpha, par("alpha0"), par("gamma"))
        c = spontaneous_curvature(coat, par("c0"), par("c_bare") if self.structure.vesicle else None)
        k = rigidity(coat, par("k_ratio")) if self.structure.rigidity else 1.0
        return Fields(x=X, y=Y, psi=Psi, dpsi=dpsi, h=h, alpha=alpha, coat=coat, c=c, k=k, ds=ds, dsm=dsm)

    def integrate(self, ds, values):
        """ds sum_j w_j values_j per interval, (n, 1): int values ds."""
        return ds * ca.mtimes(values, self._w)

    def start_curvature(self, psi_start, Psi, ds):
        """psi' at the start of each interval, (n, 1): H(0) R0 in interval 0 (psi ~ H(0) s)."""
        return ca.mtimes(ca.horzcat(psi_start, Psi), self._D0) / ds

    def area_residual(self, X, ds, alpha_start, alpha_end):
        """The local area constraint of each interval, int x ds - (alpha_end - alpha_start)."""
        return self.integrate(ds, X) - (alpha_end - alpha_start)

    # ---- energy ------------------------------------------------------------------------------
    def _terms(self, every: bool):
        return energy.REGISTRY if every else self.cost_terms

    def node_places(self, every: bool = False) -> tuple:
        """The nodes the terms (every: all, else the minimized ones present) are evaluated at:
        energy.EDGE and names of per-interval selector parameters (casmem.model.energy.Term.where;
        a selector only with its term present: the parameter is not in an NLP without it)."""
        return tuple(dict.fromkeys(t.where for t in self._terms(every) if t.where not in (energy.AREA, energy.CLOSED)
                                   and (t.where == energy.EDGE or self.structure.has(t.needs))))

    def measures(self, f: Optional[Fields], par: Callable, nodes: Optional[dict] = None,
                 every: bool = False) -> dict:
        """{measure name: M} of the minimized terms present (every: of every term, as reported;
        a term its structure leaves out only if it reads no parameters, e.g. the volume without
        the pressure term). Area terms: their integrals per interval, (n, 1), on the fields f.
        Node terms: their values at nodes[place] = (Node, weight), times the weight if it is
        not None (a selector: 1 on the interval that ends at that node). Either kind is left
        out when f / the node is None. A closed surface's constants (energy.CLOSED): their values,
        on a vesicle only."""
        out = {}
        nodes = nodes or {}
        for t in self._terms(every):
            key = t.measure_name
            if key in out or (t.reads and not self.structure.has(t.needs)):
                continue
            if t.where == energy.AREA:
                if f is not None:
                    out[key] = self.integrate(f.ds, t.value(f, par) * f.x)
            elif t.where == energy.CLOSED:
                if self.structure.vesicle:
                    out[key] = t.value(None, par)
            elif t.where in nodes:
                node, weight = nodes[t.where]
                v = t.value(node, par)
                out[key] = v if weight is None else weight * v
        return out

    def terms(self, measures: dict, par: Callable, every: bool = False) -> dict:
        """{term: coefficient * measure} from `measures` (the same terms' and domain's). every:
        every term, 0 for those the structure leaves out."""
        out = {}
        for t in self._terms(every):
            if not self.structure.has(t.needs):
                out[t.name] = 0.0
                continue
            if t.measure_name not in measures:
                continue
            v = measures[t.measure_name]
            out[t.name] = v if t.coefficient is None else par(t.coefficient) * v
        return out

    # ---- the load ----------------------------------------------------------------------------
    def load_parts(self, f: Fields, par: Callable):
        """(num, den) per interval, (n, 1) each, of a distributed load's displacement num / den
        (casmem.model.loads); None for a point load at the pole (`pole_load`)."""
        load = self.load
        band = (par("band_start"), par("band_stop")) if load.uses_band else (None, None)
        w = load.weight(f.alpha, par("alpha0"), par("gamma"), *band, coat=f.coat)
        if w is None:
            return None
        coord = f.y if load.coordinate == "y" else f.x
        return self.integrate(f.ds, w * f.x * coord), self.integrate(f.ds, w * f.x)

    @staticmethod
    def pole_load(y_pole):
        """(num, den) of a point load at the pole: its displacement is the tip height."""
        return y_pole, 1.0
