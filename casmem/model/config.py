"""YAML configs: one schema table gives defaults, validation and the commented default.

Configs are in physical units (docs/model.md, units). `load_config` returns a
fully resolved nested dict or raises ConfigError naming the key, the value and
the allowed range, before any solve.
"""
from __future__ import annotations

import copy
import math
import re
import reprlib
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Any, Optional

import yaml

from . import methods
from .errors import ConfigError
from .loads import LOAD_TYPES, VESICLE_LOADS as _VESICLE_LOADS


# A config is a page of text (the shipped ones are about 1 kB); the pure-Python YAML loader
# takes about a second per MB, so a larger file or --set value is refused before it is parsed.
MAX_CONFIG_BYTES = 1 << 20


class _Short(reprlib.Repr):
    """Values as messages show them: a few items and levels, no integer spelled out past 40
    digits (Python refuses to convert more than 4,300, and an aliased YAML structure can be
    exponentially long written out)."""

    def __init__(self):
        super().__init__()
        self.maxlevel, self.maxdict, self.maxlist, self.maxtuple, self.maxset = 2, 4, 4, 4, 4
        self.maxstring, self.maxother, self.maxlong = 60, 60, 40

    def repr_int(self, x, level):
        if abs(x).bit_length() > 128:
            return f"<an integer of {_digits(x)} digits>"
        return super().repr_int(x, level)


def _digits(n: int) -> int:
    return int(math.log10(abs(n))) + 1 if n else 1


def show(value) -> str:
    """repr(value), short: for error messages."""
    return _Short().repr(value)


class HugeInt:
    """A YAML integer literal too long for Python to convert (more than 4,300 digits): kept as
    its digit count, so that the key it was given for is named in the error."""

    def __init__(self, digits: int):
        self.digits = digits

    def __repr__(self):
        return f"<an integer of {self.digits} digits>"


def _scalar(value):
    """numpy scalars (and 0-d arrays) as the Python numbers they hold."""
    if getattr(value, "shape", None) == () and callable(getattr(value, "item", None)):
        try:
            return value.item()
        except (TypeError, ValueError):
            return value
    return value


@dataclass(frozen=True)
class Key:
    kind: type                  # float, int, str, bool, dict (a mapping, checked by its own function)
    default: Any
    lo: Optional[float] = None  # inclusive bounds unless open_lo/open_hi
    hi: Optional[float] = None
    open_lo: bool = False
    open_hi: bool = False
    choices: Optional[Sequence] = None     # a tuple, or a registry's live names (casmem.model.methods)
    doc: Any = ""                          # a string, or a function giving one (a registry's)
    nullable: bool = False

    def text(self) -> str:
        """The key's doc."""
        return self.doc() if callable(self.doc) else self.doc

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        if self.kind in (int, float):
            lo = "-inf" if self.lo is None else f"{self.lo:g}"
            hi = "inf" if self.hi is None else f"{self.hi:g}"
            return ("(" if self.open_lo else "[") + f"{lo}, {hi}" + (")" if self.open_hi else "]")
        if self.kind is bool:
            return "true or false"
        if self.kind is dict:
            return "a mapping"
        return "a string"


# key -> spec.  Sections are the first path component.
SCHEMA: dict[str, Key] = {
    "name": Key(str, "casmem scene", doc="free text, used in plot titles"),
    "geometry": Key(str, "patch", choices=("patch", "vesicle"), doc="patch: a membrane patch with a free edge under tension (membrane.*); vesicle: a closed surface from pole to pole of prescribed area and reduced volume (vesicle.*), its tension and pressure the multipliers of those constraints"),
    "membrane.bending_rigidity": Key(float, 320.0, 0.0, 1e5, open_lo=True, doc="k of the bare membrane (pN nm; twice the usual kappa)"),
    "membrane.tension": Key(float, 0.02, 0.0, 10.0, doc="edge tension lambda0 (pN/nm)"),
    "membrane.pressure": Key(float, 0.0, -1.0, 1.0, doc="pressure p (pN/nm^2); p > 0 pushes along +n, into the bud"),
    "membrane.patch_radius": Key(float, 400.0, 1.0, 1e4, doc="flat radius of the patch (nm); alpha_max = R^2 / (2 R0^2)"),
    "membrane.edge_condition": Key(str, "natural", choices=("natural", "paper"), doc="natural: the energy's own, lambda(edge) = lambda0 + k H_edge^2; paper: lambda(edge) = lambda0 (the paper's BVP; a fixed point on the edge work, a few warm re-solves per step)"),
    "membrane.gaussian_modulus": Key(float, 0.0, -1e5, 1e5, doc="Gaussian modulus kbar of the bare membrane (pN nm; W = k (H - C)^2 + kbar K); a uniform kbar is a boundary term (Gauss-Bonnet: 2 pi kbar (1 - cos psi_edge) = 0 for the flat patch edge, 4 pi kbar on a closed vesicle) and changes no shape"),
    "membrane.spontaneous_curvature": Key(float, 0.0, -0.5, 0.5, doc="C of the membrane outside the coat (1/nm; W = k (H - C)^2, so SBL's reduced c0 = 2 C R0, R0 = sqrt(A / 4 pi)); geometry: vesicle only"),
    "membrane.temperature": Key(float, None, 0.0, 1000.0, open_lo=True, nullable=True, doc="K; null: kBT = 4.114 pN nm"),
    "coat.area": Key(float, 10000.0, 0.0, None, doc="coat area (nm^2 of material area)"),
    "coat.spontaneous_curvature": Key(float, 0.02, -0.5, 0.5, doc="C0 (1/nm)"),
    "coat.bending_rigidity": Key(float, None, 0.0, 1e5, open_lo=True, nullable=True, doc="k of the coat (pN nm); null: same as the membrane"),
    "coat.gaussian_modulus": Key(float, None, -1e5, 1e5, nullable=True, doc="Gaussian modulus kbar of the coat (pN nm), switched on with the coat's tanh profile like coat.bending_rigidity; null: same as the membrane"),
    "coat.line_tension": Key(float, 0.0, 0.0, 1e3, doc="line tension tau at the coat edge (pN): the energy 2 pi r(a_coat) tau at the coat edge's material point"),
    "coat.edge_sharpness": Key(float, 20.0, 0.1, 1000.0, doc="gamma of the tanh switch (per unit alpha = a / (2 pi R0^2))"),
    "vesicle.area": Key(float, 4.0e4 * math.pi, 1.0, 1e10, doc="total membrane area A (nm^2) of a vesicle; R0 = sqrt(A / 4 pi) (default: R0 = 100 nm)"),
    "vesicle.reduced_volume": Key(float, 0.9, 0.0, 1.0, open_lo=True, open_hi=True, doc="v = 3 V / (4 pi R0^3), the enclosed volume over the sphere's of the same area (1: the sphere itself, whose tension and pressure are not determined)"),
    "vesicle.reduced_area_difference": Key(float, None, 0.0, 10.0, open_lo=True, nullable=True, doc="m = int H dA / (4 pi R0) (1 for a sphere) prescribed: the bilayer-coupling model, its multiplier reported; null: the spontaneous-curvature model"),
    "vesicle.start_shape": Key(str, "prolate", choices=("prolate", "oblate", "pear", "stomatocyte"), doc="the shape a vesicle's first solve starts from (the branch it lands on): a spheroid of the reduced volume, or two spheres on a narrow neck (pear: the bud outside; stomatocyte: inside), their radii those of the budding limit shape"),
    "vesicle.symmetric": Key(bool, False, doc="true: hold the vesicle up-down symmetric (its two halves mirror images: the NLP's symmetry rows, casmem.transcription.vesicle), which excludes the antisymmetric (pear) modes, so an up-down symmetric branch (prolate-1 below C1^pear, through its fold M^pro onto prolate-2) is a constrained minimizer where it is a saddle of the free problem; needs an even mesh.intervals, an up-down symmetric start shape (prolate, oblate) and no coat; false: no symmetry rows"),
    "load.type": Key(str, None, choices=LOAD_TYPES, nullable=True, doc="null: no load (casmem.model.loads)"),
    "load.control": Key(str, "displacement", choices=("displacement", "tip_depth", "tip_curvature"), doc="what load.value prescribes"),
    "load.value": Key(float, 0.0, doc="nm for displacement/tip_depth, 1/nm for tip_curvature"),
    "load.band_start": Key(float, None, 0.0, None, nullable=True, doc="collar band start (nm^2 material area); null: the coat edge"),
    "load.band_width": Key(float, 2000.0, 0.0, None, open_lo=True, doc="collar band width (nm^2 material area)"),
    "scan.parameter": Key(str, None, nullable=True, doc="numeric key to scan, e.g. coat.area; null: a single solve"),
    "scan.start": Key(float, None, nullable=True, doc="first value (both ends included)"),
    "scan.stop": Key(float, None, nullable=True, doc="last value"),
    "scan.steps": Key(int, 50, 1, 100000, doc="number of solutions from start to stop, both included"),
    "scan.spacing": Key(str, "linear", choices=("linear", "log"), doc="grid spacing"),
    "scan.stop_when.neck_radius_below": Key(float, None, 0.0, None, open_lo=True, nullable=True, doc="stop when the neck radius (nm) falls below this"),
    "scan.method": Key(str, "continuation", choices=methods.NAMES, doc=methods.doc),
    "mesh.intervals": Key(int, None, 8, 20000, nullable=True, doc="material intervals N; null: chosen and adapted by the error control for solver.accuracy (120 without it); a number: that many, fixed (every row still carries its error estimates and says whether solver.accuracy is met)"),
    "mesh.degree": Key(int, None, 1, 8, nullable=True, doc="Radau collocation degree; null: chosen for solver.accuracy (4 without it); a number: that degree (with mesh.intervals null the error control adapts the intervals at this degree)"),
    "mesh.edge_cluster": Key(float, 12.0, 0.0, 1000.0, doc="node clustering at the coat edge (0: none)"),
    "mesh.adapt": Key(bool, True, doc="place nodes in the arc length of the previous solution (resolves closing necks)"),
    "mesh.remesh_drift": Key(float, 0.15, 0.0, None, doc="keep the mesh from step to step (its nodes moving with the coat edge) until it drifts this far from equidistributing the mesh monitor on the last solution, then re-place the nodes (with mesh.adapt); 0: re-place them every step"),
    "solver.accuracy": Key(float, 1e-8, 1e-10, 1e-2, nullable=True, doc="the tolerance every row meets: a relative error of every output (H(0), z(0), neck radius, energies, force, fold areas) with absolute floors where an output can be ~0 (1e-4 1/nm, 1 nm, 1 nm, 1 kBT, 1 pN, 1 nm^2); after each step the error of every output is estimated (the step re-solved on the same intervals at degree d + 2: the <output>_error_estimate columns) and where it exceeds this the mesh is refined where the error is and the step solved again (casmem.solvers.control); a row that cannot meet it says so (flag inaccurate); null: no tolerance (the mesh as set, estimates only); a closed vesicle (geometry: vesicle) is under it too (its estimate: the step re-solved on every interval halved; its traced points are estimated, not refined)"),
    "solver.method": Key(str, "newton", choices=("newton", "ipopt"), doc="warm steps: newton (a Newton-KKT corrector with a tangent predictor on the banded condensed NLP; IPOPT takes the first solve and any step it cannot), or ipopt for every solve"),
    "solver.tol": Key(float, 1e-10, 0.0, 1e-3, open_lo=True, doc="IPOPT tol"),
    "solver.error_every": Key(int, 1, 0, 100000, doc="1: every row's error estimates are its own (<output>_error_estimate in summary.csv: the step re-solved on the same intervals at degree d + 2); more: they are computed at most this many steps apart while steady and below a quarter of solver.accuracy, the rows between carrying the last one grown at the rate of the last two (error_from_step in run.json; such a carry can flatter where the error grows abruptly, e.g. a closing neck); 0: no estimate (and no error control)"),
    "solver.max_iter": Key(int, 60, 1, 100000, doc="IPOPT max_iter per solve; a warm-started step that needs more is better halved"),
    "solver.max_halvings": Key(int, 6, 0, 30, doc="step halvings before a step is recorded as failed"),
    "solver.jump_threshold": Key(float, 0.05, 0.0, None, open_lo=True, doc="relative change in tip curvature/height that triggers the fold test"),
    "output.dir": Key(str, None, nullable=True, doc="null: results/<name>"),
    # casmem sweep: a grid of (lambda0, C0) cases, each the config's scan (casmem/sweeps)
    "sweep.tension.start": Key(float, 1e-4, 0.0, 10.0, open_lo=True, doc="first edge tension lambda0 (pN/nm)"),
    "sweep.tension.stop": Key(float, 1.0, 0.0, 10.0, open_lo=True, doc="last edge tension (pN/nm)"),
    "sweep.tension.steps": Key(int, 7, 1, 1000, doc="number of tensions, both ends included"),
    "sweep.tension.spacing": Key(str, "log", choices=("linear", "log"), doc="tension grid spacing"),
    "sweep.spontaneous_curvature.start": Key(float, 0.0, -0.5, 0.5, doc="first coat C0 (1/nm)"),
    "sweep.spontaneous_curvature.stop": Key(float, 0.05, -0.5, 0.5, doc="last coat C0 (1/nm)"),
    "sweep.spontaneous_curvature.steps": Key(int, 6, 1, 1000, doc="number of C0 values, both ends included"),
    "sweep.spontaneous_curvature.spacing": Key(str, "linear", choices=("linear", "log"), doc="C0 grid spacing"),
    # a grid over any numeric keys instead (needed for geometry: vesicle): sweep.x replaces the tension
    # axis, sweep.y the C0 axis (null: a one-axis sweep over sweep.x)
    "sweep.x.key": Key(str, None, nullable=True, doc="a numeric key for the first axis instead of membrane.tension (e.g. membrane.spontaneous_curvature for vesicles); null: the (lambda0, C0) grid above"),
    "sweep.x.start": Key(float, None, nullable=True, doc="first value of sweep.x.key"),
    "sweep.x.stop": Key(float, None, nullable=True, doc="last value of sweep.x.key"),
    "sweep.x.steps": Key(int, 2, 1, 1000, doc="number of values, both ends included"),
    "sweep.x.spacing": Key(str, "linear", choices=("linear", "log"), doc="grid spacing"),
    "sweep.y.key": Key(str, None, nullable=True, doc="a numeric key for the second axis (with sweep.x.key); null: one axis"),
    "sweep.y.start": Key(float, None, nullable=True, doc="first value of sweep.y.key"),
    "sweep.y.stop": Key(float, None, nullable=True, doc="last value of sweep.y.key"),
    "sweep.y.steps": Key(int, 2, 1, 1000, doc="number of values, both ends included"),
    "sweep.y.spacing": Key(str, "linear", choices=("linear", "log"), doc="grid spacing"),
    "sweep.scale_with_c0": Key(bool, True, doc="scale coat areas by (C_ref/C0)^2 and the patch radius by C_ref/C0, C_ref = coat.spontaneous_curvature (the paper sized its phase-diagram patches by 1/C0)"),
    "sweep.workers": Key(int, 2, 1, 4096, doc="parallel cases (processes)"),
    "sweep.backend": Key(str, "loky", choices=("loky", "multiprocessing", "threading", "dask", "sequential"), nullable=True, doc="joblib backend; dask needs a dask.distributed Client; null: the active joblib.parallel_backend"),
    "sweep.case_plots": Key(bool, False, doc="write each case's plots too"),
    "sweep.fold_curves": Key(bool, False, doc="also compute, per nonzero C0 of a coat-area sweep, the curve of folds in (lambda0, coat area), its cusp and the open boundary (cusps.csv, cusps.json; the bistable band on phase_diagram.png); a vesicle sweep over sweep.x.key membrane.spontaneous_curvature: per branch whose scan is a vesicle.reduced_volume trace, the fold line of its first traced fold in C, from the first sweep.x value whose case has one to the last (fold_lines.csv, fold_lines.json; drawn on phase_diagram.png)"),
    "sweep.branches": Key(dict, None, nullable=True, doc="a vesicle sweep's branches: a mapping from a label (letters, digits, _ and -) to the dotted keys that make that branch, e.g. {prolate: {vesicle.start_shape: prolate}, oblate: {vesicle.start_shape: oblate}}; each sweep.x (x sweep.y) value x each branch is one case (cases/<label>_<values>); the energies of every two branches at the same axis values give the transition lines (lines.csv, lines.json; phase_diagram.png, branches.png); null: one branch, the config as given"),
}

# a vesicle is traced in its reduced volume or spontaneous curvature, either way (casmem.model.methods'
# trace rules read it; the patch's TRACEABLE is there)
VESICLE_TRACEABLE = methods.VESICLE_TRACEABLE
TOP_LEVEL = ("name", "geometry")
SECTIONS = ("membrane", "coat", "vesicle", "load", "scan", "mesh", "solver", "output", "sweep")
PATCH_ONLY = ("membrane.tension", "membrane.pressure", "membrane.patch_radius", "membrane.edge_condition")
VESICLE_ONLY = ("membrane.spontaneous_curvature", "vesicle.area", "vesicle.reduced_volume",
                "vesicle.reduced_area_difference", "vesicle.start_shape", "vesicle.symmetric", "sweep.branches")
_NUMERIC = tuple(k for k, v in SCHEMA.items()
                 if v.kind is float and not k.startswith(("scan.", "solver.", "mesh.", "sweep.")))
SCANNABLE = tuple(k for k in _NUMERIC if k not in VESICLE_ONLY)          # a patch's
# the coat's keys that act only through its edge or its profile: on a vesicle, only with a coat
COAT_EDGE_TERMS = ("coat.line_tension", "coat.gaussian_modulus")
VESICLE_SCANNABLE = tuple(k for k in _NUMERIC if k not in PATCH_ONLY)    # a vesicle's


def _is_group(key: str) -> bool:
    """A section or subsection (e.g. `scan.stop_when`): a mapping of keys, not a value."""
    return key not in SCHEMA and any(k.startswith(key + ".") for k in SCHEMA)


# keys added after run and sweep folders were first written (2026-12-22): left out of a config's
# identity while at their default (which keeps the behaviour of before), so a folder written
# before them still resumes and a sweep's finished cases keep their hash (identity)
LATER_KEYS = ("vesicle.symmetric", "sweep.branches")


def identity(cfg: dict) -> dict:
    """A resolved (nested) config as run and sweep folders compare it: a copy without the
    LATER_KEYS that sit at their default (casmem.sweeps.plan.config_hash,
    casmem.io.records.config_differences)."""
    out = copy.deepcopy(cfg)
    for key in LATER_KEYS:
        sec, name = key.split(".", 1)
        d = out.get(sec)
        if isinstance(d, dict) and name in d and d[name] == SCHEMA[key].default:
            del d[name]
    return out


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if not isinstance(k, str):
            raise ConfigError(f"{prefix}{show(k)}: keys are names (strings), got {type(k).__name__}")
        key = f"{prefix}{k}"
        if key in SCHEMA:            # a value, even a mapping (reported by _coerce)
            out[key] = v
        elif _is_group(key):
            if isinstance(v, dict):
                out.update(flatten(v, key + "."))
            elif v is not None:      # `stop_when:` left empty is an empty mapping
                raise ConfigError(f"{key}: expected a mapping of its keys, got {show(v)}")
        else:                        # an unknown key (reported by resolve), not walked into
            out[key] = v
    return out


def _nest(flat: dict) -> dict:
    out: dict = {}
    for key, v in flat.items():
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = v
    return out


def get(cfg: dict, key: str):
    node = cfg
    for p in key.split("."):
        node = node[p]
    return node


TINY = 1e-300   # nonzero floats below this are rejected (see _coerce)
_YAML11_EXP = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _coerce(key: str, spec: Key, value):
    value = _scalar(value)
    if value is None:
        if spec.nullable or spec.default is None:
            return None
        raise ConfigError(f"{key}: null is not allowed; expected {spec.kind.__name__} in {spec.allowed()}")
    huge = value.digits if isinstance(value, HugeInt) else (
        _digits(value) if isinstance(value, int) and not isinstance(value, bool) and abs(value).bit_length() > 1024
        else 0)
    if huge and spec.kind in (int, float):
        raise ConfigError(f"{key}: an integer of {huge} digits is "
                          + ("beyond the float range" if spec.kind is float else "out of range")
                          + f"; allowed {spec.allowed()}")
    if spec.kind is float:
        if isinstance(value, str) and _YAML11_EXP.fullmatch(value.strip()):
            value = float(value)   # YAML 1.1 reads 1e-4 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}: expected a number, got {show(value)} ({type(value).__name__})")
        try:
            value = float(value)
        except OverflowError:      # an integer literal beyond the float range
            raise ConfigError(f"{key}: an integer of {_digits(value)} digits is beyond the float "
                              f"range; allowed {spec.allowed()}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{key}: {value!r} is not finite")
        if value != 0.0 and abs(value) < TINY:
            # subnormal inputs turn into inf or 0/0 once scaled (lambda0 R0^2 / k, kBT)
            raise ConfigError(f"{key}: {value!r} is too small to compute with (|value| < {TINY:g}); "
                              f"allowed {spec.allowed()}" + (" or exactly 0" if spec.lo == 0 and not spec.open_lo else ""))
    elif spec.kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ConfigError(f"{key}: expected an integer, got {show(value)}")
    elif spec.kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {show(value)}")
    elif spec.kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {show(value)}")
    elif spec.kind is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {show(value)} ({type(value).__name__})")
    if spec.choices and value not in spec.choices:
        raise ConfigError(f"{key}: {show(value)} is not allowed; use {spec.allowed()}")
    if spec.kind in (int, float):
        lo_bad = spec.lo is not None and (value < spec.lo or (spec.open_lo and value == spec.lo))
        hi_bad = spec.hi is not None and (value > spec.hi or (spec.open_hi and value == spec.hi))
        if lo_bad or hi_bad:
            raise ConfigError(f"{key}: {value!r} is out of range; allowed {spec.allowed()}")
    return value


def resolve(raw: Optional[dict], overrides: Optional[dict] = None) -> dict:
    """Validate a raw config dict (+ dotted overrides) and return the resolved nested dict."""
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ConfigError(f"config: expected a mapping at the top level, got {type(raw).__name__}")
    if overrides is not None and not isinstance(overrides, dict):
        raise ConfigError(f"set: expected a mapping of dotted keys to values, e.g. {{'coat.area': 10000}}, "
                          f"got {show(overrides)} ({type(overrides).__name__})")
    for key in overrides or {}:
        if not isinstance(key, str):
            raise ConfigError(f"set: the key {show(key)} is not a dotted key name (a string such as 'coat.area')")
    for sec, v in raw.items():
        if sec not in TOP_LEVEL and sec not in SECTIONS:
            if isinstance(sec, str) and (sec in SCHEMA or _is_group(sec)):
                head, _, rest = sec.partition(".")
                raise ConfigError(f"{sec}: a dotted key at the top level; nest it ({head}: {{{rest}: ...}})")
            raise ConfigError(f"{_name(sec)}: unknown section; known: name, geometry, " + ", ".join(SECTIONS))
        if sec in SECTIONS and v is not None and not isinstance(v, dict):
            raise ConfigError(f"{sec}: expected a mapping, got {show(v)}")
    flat = flatten({k: (v if v is not None or k not in SECTIONS else {}) for k, v in raw.items()})
    for key, v in (overrides or {}).items():
        if _is_group(key) and not isinstance(v, dict):
            raise ConfigError(f"{key}: a section, not a key; set one of its keys, e.g. "
                              f"{next(k for k in SCHEMA if k.startswith(key + '.'))}=VALUE")
        flat.update(flatten({key: v}))     # --set coat={area: 1000} sets coat.area
    if "scan.trace" in flat:
        raise ConfigError("scan.trace: replaced by scan.method (trace: true -> method: trace)")
    unknown = [k for k in flat if k not in SCHEMA]
    if unknown:
        k = unknown[0]
        import difflib
        close = difflib.get_close_matches(k, list(SCHEMA), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]}?" if close else ""
        raise ConfigError(f"{_name(k)}: unknown key{hint}")
    res = {}
    for key, spec in SCHEMA.items():
        res[key] = _coerce(key, spec, flat.get(key, copy.deepcopy(spec.default)))
    _geometry_check(res, set(flat))
    _sweep_axes(res, set(flat))
    _cross_check(res)
    _check_given(res, set(flat))
    _sweep_branches(res)
    _vesicle_fold_lines(res)
    return _nest(res)


def _name(key) -> str:
    """A key as messages name it (a long or odd one shortened)."""
    return key if isinstance(key, str) and len(key) <= 80 else show(key)


def _check_given(c: dict, given: set) -> None:
    """Settings that would otherwise be ignored or silently defaulted."""
    load_keys = [k for k in SCHEMA if k.startswith("load.") and k != "load.type"]
    if c["load.type"] is None:
        set_keys = [k for k in load_keys if c[k] != SCHEMA[k].default]
        if set_keys:
            raise ConfigError(f"{set_keys[0]}: set, but load.type is null, so no load is applied; name the "
                              f"load (load.type: {', '.join(LOAD_TYPES)}) or remove the load settings")
    elif "load.value" not in given:
        raise ConfigError(f"load.value: required with load.type {c['load.type']} (what load.control "
                          f"{c['load.control']} prescribes: nm for displacement and tip_depth, 1/nm for "
                          f"tip_curvature); without it the load would hold its displacement at 0")
    if c["scan.parameter"] is not None and c["scan.steps"] == 1 and c["scan.stop"] != c["scan.start"]:
        raise ConfigError(f"scan.steps: 1 solves only scan.start ({c['scan.start']:g}), so scan.stop "
                          f"({c['scan.stop']:g}) would be ignored; use scan.steps >= 2, or set scan.stop "
                          f"equal to scan.start")


VESICLE_LOADS = tuple(k for k in _VESICLE_LOADS if k in LOAD_TYPES)    # the loads a vesicle takes


def _geometry_check(c: dict, given: set) -> None:
    """Keys of the other geometry are errors (they would be ignored); a vesicle has a coat only
    if coat.area is given (its default is the patch scenes' coat)."""
    vesicle = c["geometry"] == "vesicle"
    other = PATCH_ONLY if vesicle else VESICLE_ONLY
    for key in other:
        if c[key] != SCHEMA[key].default:
            why = ("a vesicle's tension and pressure are the multipliers of its area and volume (outputs); set "
                   "vesicle.area and vesicle.reduced_volume" if vesicle else "it applies to geometry: vesicle only")
            raise ConfigError(f"{key}: set, but geometry is {c['geometry']}: {why}")
    if vesicle and "coat.area" not in given:
        c["coat.area"] = 0.0
    par = c["scan.parameter"]
    if par in other:
        raise ConfigError(f"scan.parameter: {par} does not apply to geometry: {c['geometry']}")
    if c["load.type"] is not None and (c["load.type"] in VESICLE_LOADS) != vesicle:
        allowed = VESICLE_LOADS if vesicle else tuple(t for t in LOAD_TYPES if t not in VESICLE_LOADS)
        raise ConfigError(f"load.type: {c['load.type']} does not apply to geometry: {c['geometry']}; use one of "
                          + ", ".join(allowed))
    if vesicle and c["load.type"] is not None and c["load.control"] != "displacement":
        raise ConfigError("load.control: a vesicle's load prescribes its displacement (load.control: displacement)")


def _sweep_axes(c: dict, given: set) -> None:
    """sweep.x / sweep.y: scannable keys with both ends given, each end a valid value of its key;
    they replace the (lambda0, C0) grid, whose C0 scaling (sweep.scale_with_c0) is then off. A
    vesicle's sweep needs sweep.x (its tension is an output)."""
    x, y = c["sweep.x.key"], c["sweep.y.key"]
    if x is None:
        if y is not None:
            raise ConfigError("sweep.y.key: set without sweep.x.key; the first axis is sweep.x")
        return
    if "sweep.scale_with_c0" in given and c["sweep.scale_with_c0"]:
        raise ConfigError("sweep.scale_with_c0: scales the (lambda0, C0) grid's coats; with sweep.x it does not apply "
                          "(set it false or remove it)")
    c["sweep.scale_with_c0"] = False
    for ax, key in (("x", x), ("y", y)):
        if key is None:
            continue
        allowed = VESICLE_SCANNABLE if c["geometry"] == "vesicle" else SCANNABLE
        if key not in allowed:
            raise ConfigError(f"sweep.{ax}.key: {show(key)} cannot be swept; use one of " + ", ".join(allowed))
        if key == c["scan.parameter"] or (ax == "y" and key == x):
            raise ConfigError(f"sweep.{ax}.key: {key} is " + ("the scanned key" if key == c["scan.parameter"]
                                                                 else "sweep.x.key too"))
        for end in ("start", "stop"):
            v = c[f"sweep.{ax}.{end}"]
            if v is None:
                raise ConfigError(f"sweep.{ax}.{end}: required with sweep.{ax}.key")
            try:
                _coerce(key, SCHEMA[key], v)
            except ConfigError as exc:
                raise ConfigError(f"{exc} (the value of sweep.{ax}.{end})") from None
        if c[f"sweep.{ax}.spacing"] == "log" and (c[f"sweep.{ax}.start"] <= 0 or c[f"sweep.{ax}.stop"] <= 0):
            raise ConfigError(f"sweep.{ax}.spacing: log needs sweep.{ax}.start and sweep.{ax}.stop > 0")
        if c["geometry"] == "vesicle" and key in PATCH_ONLY or c["geometry"] == "patch" and key in VESICLE_ONLY:
            raise ConfigError(f"sweep.{ax}.key: {key} does not apply to geometry: {c['geometry']}")
    if c["sweep.fold_curves"] and c["geometry"] != "vesicle":
        raise ConfigError("sweep.fold_curves: the fold curves are those of the (lambda0, C0) grid; not with sweep.x")


# a branch label names case folders (cases/<label>_<values>): a short plain word
BRANCH_LABEL = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,39}")
# what a branch cannot set: the sweep's own keys, and what names or places its cases
BRANCH_FIXED = ("name", "geometry", "output.", "sweep.")


def branch_overrides(cfg: dict) -> dict:
    """{label: {dotted key: value}} of a resolved config's sweep.branches ({} if null), flattened
    (a branch may nest its keys as a config does: vesicle: {start_shape: oblate})."""
    return {label: flatten(keys or {}) for label, keys in (cfg["sweep"].get("branches") or {}).items()}


def _sweep_branches(c: dict) -> None:
    """sweep.branches (a vesicle's; a patch's is refused by _geometry_check): labels fit for
    folder names, each branch a mapping of dotted keys as --set takes them, none of the sweep's
    own or an axis key, and each branch's config valid (resolved here, so a bad key or value is
    named with its branch before any solve)."""
    branches = c["sweep.branches"]
    if branches is None:
        return
    if not branches:
        raise ConfigError("sweep.branches: an empty mapping; give at least one branch (label: {key: value}) or null")
    if c["sweep.x.key"] is None:
        raise ConfigError("sweep.branches: needs sweep.x.key (each axis value x each branch is one case)")
    axes = {c["sweep.x.key"], c["sweep.y.key"]} - {None}
    base = _nest({**c, "sweep.branches": None, "sweep.fold_curves": False})
    for label, keys in branches.items():
        if not isinstance(label, str) or not BRANCH_LABEL.fullmatch(label):
            raise ConfigError(f"sweep.branches: the label {show(label)} is not a plain name (a letter, then up to 39 "
                              "letters, digits, _ or -; it names the branch's case folders)")
        where = f"sweep.branches.{label}"
        if keys is not None and not isinstance(keys, dict):
            raise ConfigError(f"{where}: expected a mapping of dotted keys to values (e.g. {{vesicle.start_shape: "
                              f"oblate}}), got {show(keys)} ({type(keys).__name__})")
        try:
            flat = flatten(keys or {})
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        for key in flat:
            if key.startswith(BRANCH_FIXED) or key in BRANCH_FIXED:
                raise ConfigError(f"{where}: {_name(key)} is the sweep's, not a branch's; set it for the whole sweep")
            if key in axes:
                raise ConfigError(f"{where}: {key} is a sweep axis (each case sets it)")
        try:
            resolve(base, flat)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def _vesicle_fold_lines(c: dict) -> None:
    """sweep.fold_curves on a vesicle sweep: the fold line in C of a reduced-volume trace, so the
    axis is membrane.spontaneous_curvature (alone) and some branch (or the config) traces v."""
    if not c["sweep.fold_curves"] or c["geometry"] != "vesicle":
        return
    key = "membrane.spontaneous_curvature"
    if c["sweep.x.key"] != key or c["sweep.y.key"] is not None:
        raise ConfigError(f"sweep.fold_curves: a vesicle sweep's fold lines are continued in {key}; it must be "
                          f"sweep.x.key, with no sweep.y (got sweep.x.key {show(c['sweep.x.key'])}"
                          + (f", sweep.y.key {c['sweep.y.key']}" if c["sweep.y.key"] else "") + ")")
    if c["sweep.x.steps"] < 2:
        raise ConfigError("sweep.fold_curves: a fold line runs from one sweep.x value to the last; needs "
                          "sweep.x.steps >= 2")
    scans = [{k: c[k] for k in ("scan.parameter", "scan.method")}]
    if c["sweep.branches"]:
        scans = [{k: flatten(b or {}).get(k, c[k]) for k in ("scan.parameter", "scan.method")}
                 for b in c["sweep.branches"].values()]
    if not any(s["scan.parameter"] == "vesicle.reduced_volume" and s["scan.method"] == "trace" for s in scans):
        raise ConfigError("sweep.fold_curves: a vesicle's fold line follows a traced fold in v; no "
                          + ("branch" if c["sweep.branches"] else "scan") + " is a trace in vesicle.reduced_volume "
                          "(scan.parameter: vesicle.reduced_volume, scan.method: trace)")


def _check_scan(c: dict, scannable, example: str):
    """The scanned key (or None) after the checks every geometry's scan shares: a scannable
    key, two valid and different ends (log spacing: positive)."""
    par = c["scan.parameter"]
    if par is None and (c["scan.start"] is not None or c["scan.stop"] is not None):
        raise ConfigError("scan.parameter: null, but scan.start/scan.stop are set; name the key to scan "
                          f"(e.g. {example}) or remove them")
    if par is None:
        return None
    if par not in scannable:
        raise ConfigError(f"scan.parameter: {show(par)} cannot be scanned; use one of " + ", ".join(scannable))
    for end in ("scan.start", "scan.stop"):
        if c[end] is None:
            raise ConfigError(f"{end}: required when scan.parameter is set")
        try:
            _coerce(par, SCHEMA[par], c[end])  # each end must be a valid value of the scanned key
        except ConfigError as exc:
            raise ConfigError(f"{exc} (the value of {end})") from None
    if c["scan.start"] == c["scan.stop"] and c["scan.steps"] > 1:
        raise ConfigError(f"scan.stop: equals scan.start ({c['scan.start']:g}); give two different ends, "
                          "or scan.steps: 1 for a single solve")
    if c["scan.spacing"] == "log" and (c["scan.start"] <= 0 or c["scan.stop"] <= 0):
        raise ConfigError("scan.spacing: log needs scan.start and scan.stop > 0")
    return par


def _cross_check(c: dict) -> None:
    if c["geometry"] == "vesicle":
        return _vesicle_cross_check(c)
    patch_area = math.pi * c["membrane.patch_radius"] ** 2
    if c["coat.area"] >= patch_area:
        raise ConfigError(f"coat.area: {c['coat.area']:g} nm^2 is not smaller than the patch area "
                          f"pi R^2 = {patch_area:.6g} nm^2 (membrane.patch_radius = {c['membrane.patch_radius']:g})")
    par = _check_scan(c, SCANNABLE, "coat.area")
    if par is not None:
        if par == "coat.area":
            top = max(c["scan.start"], c["scan.stop"])
            if top >= patch_area:
                raise ConfigError(f"scan.stop: coat.area {top:g} nm^2 reaches the patch area {patch_area:.6g} nm^2")
        if par == "membrane.patch_radius":
            low = min(c["scan.start"], c["scan.stop"])
            if c["coat.area"] >= math.pi * low ** 2:
                raise ConfigError(f"scan.start: patch_radius {low:g} nm leaves no room for coat.area {c['coat.area']:g} nm^2")
        if par.startswith("load.") and c["load.type"] is None:
            raise ConfigError(f"scan.parameter: {par} needs a load (load.type)")
    methods.validate(c)                 # the rules of the scan method (casmem.model.methods)
    if c["load.type"] is None:
        return
    if c["load.type"] == "collar_pinch":
        _check_band(c, "")
        if par in ("coat.area", "membrane.patch_radius", "load.band_start", "load.band_width"):
            for end in ("scan.start", "scan.stop"):   # the fit is monotone in each: the ends decide
                _check_band(dict(c, **{par: c[end]}), f"{end}: at {par} = {c[end]:g}, ")
    if c["load.type"] in ("coat_pull",):
        if c["coat.area"] <= 0 and par != "coat.area":
            raise ConfigError("load.type: coat_pull needs coat.area > 0")
        if par == "coat.area" and min(c["scan.start"], c["scan.stop"]) <= 0:
            end = "scan.start" if c["scan.start"] <= 0 else "scan.stop"
            raise ConfigError(f"{end}: coat_pull needs coat.area > 0 at every scan value")


def _vesicle_cross_check(c: dict) -> None:
    """The scan and the coat of a vesicle (`_cross_check` for geometry: vesicle)."""
    par = _check_scan(c, VESICLE_SCANNABLE, "vesicle.reduced_volume")
    ends = (c["scan.start"], c["scan.stop"])
    coat = max(ends) if par == "coat.area" else c["coat.area"]
    area = min(ends) if par == "vesicle.area" else c["vesicle.area"]
    if coat >= area:
        raise ConfigError(f"coat.area: a {coat:g} nm^2 coat does not fit on the vesicle (vesicle.area {area:g} nm^2)")
    for key in COAT_EDGE_TERMS:         # (a patch's default coat is there; a vesicle's only if given)
        if coat <= 0 and (par == key or c[key] != SCHEMA[key].default):
            raise ConfigError(f"{key}: set, but the vesicle has no coat (coat.area 0), so it would be ignored: "
                              "give coat.area (the domain whose edge and profile it acts on; membrane."
                              "gaussian_modulus is the membrane's, 4 pi kbar on a closed surface)")
    if c["vesicle.symmetric"]:
        _check_symmetric(c, par)
    methods.validate(c)                 # the rules of the scan method (casmem.model.methods; geometry-aware)
    if par == "vesicle.reduced_area_difference" and c["vesicle.reduced_area_difference"] is None:
        c["vesicle.reduced_area_difference"] = c["scan.start"]      # the bilayer-coupling model, scanned


SYMMETRIC_SHAPES = ("prolate", "oblate")     # the up-down symmetric start shapes (vesicle.symmetric)


def _check_symmetric(c: dict, par) -> None:
    """vesicle.symmetric pairs half N's interval i with half S's interval i (each from its own
    pole): an even number of intervals, a start shape that is its own mirror image, and no coat
    (it sits on the first pole)."""
    n = c["mesh.intervals"]
    if n is not None and n % 2:
        raise ConfigError(f"mesh.intervals: vesicle.symmetric pairs the two halves' intervals, so it needs an "
                          f"even number of intervals, got {n}")
    if c["vesicle.start_shape"] not in SYMMETRIC_SHAPES:
        raise ConfigError(f"vesicle.start_shape: {c['vesicle.start_shape']} is not up-down symmetric (its bud is "
                          f"on one side), so vesicle.symmetric: true cannot hold it; use one of "
                          f"{', '.join(SYMMETRIC_SHAPES)}, or vesicle.symmetric: false")
    if c["coat.area"] > 0 or par == "coat.area":
        raise ConfigError("coat.area: a coat sits on the first pole, so the vesicle is not up-down symmetric; "
                          "vesicle.symmetric: true needs no coat (coat.area 0)")


def collar_band(value) -> tuple[float, float]:
    """The collar band [start, stop] (material nm^2; it starts at the coat edge unless
    load.band_start is set); `value(key)` reads a dotted config key."""
    start = value("load.band_start")
    start = value("coat.area") if start is None else start
    return start, start + value("load.band_width")


def _check_band(c: dict, where: str) -> None:
    """The collar band [start, start + width] (material area) must lie inside the patch."""
    patch_area = math.pi * c["membrane.patch_radius"] ** 2
    start, stop = collar_band(c.__getitem__)
    if c["load.band_start"] is not None and start >= patch_area:
        raise ConfigError(f"{where or 'load.band_start: '}the collar band starts at {start:g} nm^2, outside the "
                          f"patch ({patch_area:.6g} nm^2)")
    if stop >= patch_area:
        raise ConfigError(f"{where or 'load.band_width: '}the collar band [{start:g}, {stop:g}] "
                          f"nm^2 does not fit in the patch ({patch_area:.6g} nm^2)")


def integer_arg(name: str, value, lo: int, hint: str = ""):
    """An integer argument of the API (numpy integers too; None passes), else ConfigError."""
    if value is None:
        return None
    v = _scalar(value)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"{name}: expected an integer >= {lo}{hint}, got {show(value)}")
    return v


def path_arg(name: str, value, what: str):
    """A path argument of the API (str or os.PathLike; None passes), else ConfigError."""
    if value is None or isinstance(value, str) or hasattr(value, "__fspath__"):
        return value
    raise ConfigError(f"{name}: expected {what}, got {show(value)} ({type(value).__name__})")


def parse_override(text: str) -> tuple[str, Any]:
    """'key=value' from the command line; the value is parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"--set {show(text)}: expected key=value, e.g. membrane.tension=0.02")
    key, val = text.split("=", 1)
    key = key.strip()
    if len(val) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{_name(key)}: the --set value has {len(val):,} characters; a value is at most "
                          f"{MAX_CONFIG_BYTES:,}")
    if not key:
        raise ConfigError(f"--set {show(text)}: no key before '='; expected key=value, e.g. membrane.tension=0.02")
    try:
        value = yaml.load(val, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{_name(key)}: cannot parse {show(val)}: {exc}") from None
    return key, value


def load_config(path, overrides: Optional[list[str]] = None) -> dict:
    """The resolved config of a YAML file with `--set key=value` overrides (strings)."""
    return resolve(read_yaml(path), dict(parse_override(t) for t in (overrides or [])))


def load(config, overrides: Optional[dict] = None) -> dict:
    """The resolved config of a YAML path or a dict with the YAML's keys, with dotted-key
    overrides ({"membrane.tension": 0.2}); ConfigError names the key and what is allowed."""
    if isinstance(config, dict):
        return resolve(copy.deepcopy(config), overrides)
    if not isinstance(config, (str, bytes)) and not hasattr(config, "__fspath__"):
        raise ConfigError(f"config: expected a YAML path or a dict, got {type(config).__name__}")
    return resolve(read_yaml(config), overrides)


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, but a key given twice in one mapping is an error (YAML keeps the
    last one silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {show(key)} is given twice in one mapping", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node):
        try:
            return super().construct_yaml_int(node)
        except ValueError:          # more digits than int() converts: named by resolve
            return HugeInt(sum(c.isdigit() for c in node.value))


_UniqueKeyLoader.add_constructor("tag:yaml.org,2002:int", _UniqueKeyLoader.construct_yaml_int)


def read_yaml(path) -> dict:
    """A config file's raw mapping (not yet validated)."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_CONFIG_BYTES + 1)
        if len(data) > MAX_CONFIG_BYTES:
            raise ConfigError(f"{path}: more than {MAX_CONFIG_BYTES:,} bytes; a config file is at most "
                              f"{MAX_CONFIG_BYTES:,} bytes (`casmem config` prints every key)")
        raw = yaml.load(data.decode("utf-8"), Loader=_UniqueKeyLoader)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text (UTF-8) file: {exc}") from None
    except OSError as exc:     # a directory, no permission, ...
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if raw is None:
        raise ConfigError(f"{path}: the config file is empty; write at least a name "
                          "(`casmem config` prints every key with its default)")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: expected a mapping of sections (membrane:, coat:, ...) at the top level, "
                          f"got {type(raw).__name__}")
    return raw


def default_yaml() -> str:
    """The commented default config (`casmem config`)."""
    lines = ["# casmem config: physical units; every key is optional and shown with its default.",
             "# Energy convention: W = k (H - C)^2 + kbar K, k twice the usual kappa; + 2 pi r tau at the coat edge.", ""]
    current = None
    for key, spec in SCHEMA.items():
        parts = key.split(".")
        if len(parts) == 1:
            lines.append(f"{key}: {yaml.safe_dump(spec.default).strip().removesuffix('...').strip()}   # {spec.text()}")
            continue
        sec = parts[0]
        if sec != current:
            lines.append(f"{sec}:")
            current = sec
            sub = None
        indent = "  "
        if len(parts) == 3:
            if sub != parts[1]:
                lines.append(f"  {parts[1]}:")
                sub = parts[1]
            indent = "    "
        val = "null" if spec.default is None else yaml.safe_dump(spec.default).strip().removesuffix("...").strip()
        rng = f" allowed {spec.allowed()}" if spec.kind is not str or spec.choices else ""
        lines.append(f"{indent}{parts[-1]}: {val}   # {spec.text()};{rng}")
    return "\n".join(lines) + "\n"
