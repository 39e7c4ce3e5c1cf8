"""A validated physical scene (from a resolved config), its dimensionless form and the terms it needs."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..model import config as cfgmod
from ..model.physics import Dimensionless, R0_NM, KBT_PN_NM, area_to_alpha, coat_switch

BOLTZMANN_PN_NM_PER_K = 1.380649e-2


@dataclass(frozen=True)
class Scene:
    """Physical inputs of one solve (nm, pN, pN nm). Immutable; `with_value` makes a copy."""
    cfg: dict

    # --- physical accessors --------------------------------------------------
    def get(self, key: str):
        return cfgmod.get(self.cfg, key)

    @property
    def k_bare(self) -> float:
        return self.get("membrane.bending_rigidity")

    @property
    def k_coat(self) -> float:
        k = self.get("coat.bending_rigidity")
        return self.k_bare if k is None else k

    @property
    def kbar_bare(self) -> float:
        return self.get("membrane.gaussian_modulus")

    @property
    def kbar_coat(self) -> float:
        kb = self.get("coat.gaussian_modulus")
        return self.kbar_bare if kb is None else kb

    @property
    def kbt(self) -> float:
        t = self.get("membrane.temperature")
        return KBT_PN_NM if t is None else BOLTZMANN_PN_NM_PER_K * t

    @property
    def band(self) -> tuple[float, float]:
        """Collar band (nm^2 of material area)."""
        return cfgmod.collar_band(self.get)

    def notes(self) -> list[str]:
        """Advice on settings that are valid but probably not what was meant (printed by
        `casmem run`, kept in run.json)."""
        out = []
        coat_acts = self.get("coat.spontaneous_curvature") != 0.0 or self.k_coat != self.k_bare
        par = self.get("scan.parameter")
        areas = [self.get("coat.area")]
        if par == "coat.area":
            areas = [self.get("scan.start"), self.get("scan.stop")]
        gamma = self.get("coat.edge_sharpness")
        if par == "coat.edge_sharpness":
            gamma = min(self.get("scan.start"), self.get("scan.stop"))
        smallest = min(a for a in areas)
        s_pole = float(coat_switch(0.0, area_to_alpha(smallest), gamma)) if smallest > 0 else 0.0
        if coat_acts and smallest > 0 and s_pole < 0.99:
            width = 2.0 * math.pi * R0_NM ** 2 * 2.0 / gamma
            out.append(f"coat.area: a {smallest:g} nm^2 coat is not much larger than its tanh edge "
                       f"(coat.edge_sharpness {gamma:g}: about {width:.0f} nm^2 wide), so the coat reaches "
                       f"only {100 * s_pole:.0f}% of coat.spontaneous_curvature (and coat.bending_rigidity) "
                       f"at the pole; raise coat.edge_sharpness or coat.area if that is not meant")
        return out

    def with_value(self, key: str, value: float) -> "Scene":
        """A scene with one value changed. Only the mappings on the key's path are copied (the
        rest is shared: a Scene's cfg is never modified in place), not the whole config, since
        every continuation step makes one."""
        parts = key.split(".")
        cfg = dict(self.cfg)
        node = cfg
        for p in parts[:-1]:
            node[p] = dict(node[p])
            node = node[p]
        node[parts[-1]] = float(value)
        return Scene(cfg)

    def with_mesh(self, n: int, degree: Optional[int] = None) -> "Scene":
        """The same scene on n mesh intervals (of this degree; None: the scene's own)."""
        mesh = dict(self.cfg["mesh"], intervals=int(n))
        if degree is not None:
            mesh["degree"] = int(degree)
        return Scene(dict(self.cfg, mesh=mesh))

    def with_intervals(self, n: int) -> "Scene":
        """The same scene on n mesh intervals (a refined or a fitted mesh)."""
        return self.with_mesh(n)

    # --- numerics ---------------------------------------------------------------
    @property
    def vesicle(self) -> bool:
        return self.get("geometry") == "vesicle"

    def dimensionless(self) -> Dimensionless:
        if self.vesicle:
            return self._vesicle_dimensionless()
        R0 = R0_NM
        k0 = self.k_bare
        return Dimensionless(
            alpha_max=0.5 * (self.get("membrane.patch_radius") / R0) ** 2,
            alpha0=area_to_alpha(self.get("coat.area"), R0),
            gamma=self.get("coat.edge_sharpness"),
            c0=self.get("coat.spontaneous_curvature") * R0,
            k_ratio=self.k_coat / k0,
            lam0=self.get("membrane.tension") * R0 ** 2 / k0,
            pressure=self.get("membrane.pressure") * R0 ** 3 / k0,
            k_bare=k0, R0=R0,
            kbar_bare=self.kbar_bare / k0, kbar_coat=self.kbar_coat / k0,
            line_tension=self.get("coat.line_tension") * R0 / k0)

    def _vesicle_dimensionless(self) -> Dimensionless:
        """A vesicle in its own units: lengths in R0 = sqrt(A / 4 pi) (so alpha runs from 0 to 2
        and every vesicle of the same reduced volume and c0 is one dimensionless problem), the
        coat's edge as sharp in nm^2 as on a patch (gamma per unit alpha of R0_NM), no edge
        tension or pressure (both are multipliers). Without a coat (coat.area 0) the coat's C0,
        k and kbar are the membrane's, so the coat switch multiplies zero (and the coat edge's
        line tension has no edge: its selector is 0)."""
        area = self.get("vesicle.area")
        R0 = math.sqrt(area / (4.0 * math.pi))
        k0 = self.k_bare
        c_bare = self.get("membrane.spontaneous_curvature") * R0
        coat = self.get("coat.area")
        m = self.get("vesicle.reduced_area_difference")
        return Dimensionless(
            alpha_max=area / (2.0 * math.pi * R0 ** 2), alpha0=area_to_alpha(coat, R0),
            gamma=self.get("coat.edge_sharpness") * (R0 / R0_NM) ** 2,
            c0=self.get("coat.spontaneous_curvature") * R0 if coat > 0 else c_bare,
            k_ratio=self.k_coat / k0 if coat > 0 else 1.0, lam0=0.0, pressure=0.0, k_bare=k0, R0=R0,
            kbar_bare=self.kbar_bare / k0, kbar_coat=(self.kbar_coat if coat > 0 else self.kbar_bare) / k0,
            line_tension=self.get("coat.line_tension") * R0 / k0,
            c_bare=c_bare, volume=2.0 * self.get("vesicle.reduced_volume") / 3.0,
            area_difference=float("nan") if m is None else 2.0 * m)

    def needs(self) -> dict:
        """Which terms this scene (or its scan) needs: the flags of casmem.model.energy's terms and
        of the fields (pressure: the pressure term; rigidity: a rigidity field; load: the load
        type or None). The discretization adds the mesh (casmem.transcription.structure)."""
        scan = self.get("scan.parameter")
        pressure = self.get("membrane.pressure") != 0.0 or scan == "membrane.pressure"
        rigidity = self.k_coat != self.k_bare or scan == "coat.bending_rigidity"
        if scan == "membrane.bending_rigidity" and self.get("coat.bending_rigidity") is not None:
            rigidity = True
        # a uniform Gaussian modulus is a boundary term (docs/model.md): only a step under the coat
        gaussian = self.kbar_coat != self.kbar_bare or scan == "coat.gaussian_modulus"
        if scan == "membrane.gaussian_modulus" and self.get("coat.gaussian_modulus") is not None:
            gaussian = True
        line_tension = self.get("coat.line_tension") != 0.0 or scan == "coat.line_tension"
        if self.vesicle:     # the coat's terms only with a coat (a uniform kbar: a constant, no flag)
            coated = self.get("coat.area") > 0 or scan == "coat.area"
            return {"pressure": False, "rigidity": coated and rigidity, "load": self.get("load.type"),
                    "gaussian": coated and gaussian, "line_tension": coated and line_tension,
                    "vesicle": True, "area_difference": self.get("vesicle.reduced_area_difference") is not None,
                    "symmetric": bool(self.get("vesicle.symmetric"))}
        return {"pressure": pressure, "rigidity": rigidity, "load": self.get("load.type"),
                "gaussian": gaussian, "line_tension": line_tension}

    def ipopt_options(self) -> dict:
        return {"tol": self.get("solver.tol"), "max_iter": self.get("solver.max_iter")}

    def load_target_dimensionless(self, value_nm: float) -> float:
        return value_nm / self.dimensionless().R0


def scan_values(scene: Scene) -> np.ndarray:
    par = scene.get("scan.parameter")
    if par is None:
        return np.array([])
    return grid(scene.get("scan.start"), scene.get("scan.stop"), scene.get("scan.steps"),
                scene.get("scan.spacing"))


def grid(start: float, stop: float, steps: int, spacing: str = "linear") -> np.ndarray:
    """`steps` values from start to stop, both included, evenly spaced (log: in log)."""
    if spacing == "log":
        return np.geomspace(start, stop, steps)
    return np.linspace(start, stop, steps)
