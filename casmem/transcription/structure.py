"""The structure of an NLP: what decides its variables, constraints and sparsity."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from .mesh import mesh_of


@dataclass(frozen=True)
class Structure:
    """The mesh size and the terms present (the physics flags of casmem.model.scene.Scene.needs):
    one NLP per Structure, rebuilt only when this changes."""
    intervals: int
    degree: int = 3
    pressure: bool = False
    rigidity: bool = False
    load: Optional[str] = None   # a key of casmem.model.loads.LOADS
    gaussian: bool = False       # a Gaussian-modulus step under the coat
    line_tension: bool = False   # a line tension at the coat edge
    vesicle: bool = False        # a closed surface from pole to pole (casmem.transcription.vesicle)
    area_difference: bool = False   # a vesicle's int H dA prescribed (the bilayer-coupling model)
    symmetric: bool = False      # a vesicle held up-down symmetric (the NLP's symmetry rows)

    def has(self, flag: Optional[str]) -> bool:
        """Whether a term or parameter that needs `flag` is present (None: always; "load": any load)."""
        if flag is None:
            return True
        if flag == "load":
            return self.load is not None
        return bool(getattr(self, flag))


def structure_of(scene) -> Structure:
    """The NLP structure of a scene: its mesh (intervals, degree: casmem.transcription.mesh.mesh_of)
    and the terms it needs."""
    n, d = mesh_of(scene)
    return Structure(intervals=n, degree=d, **scene.needs())
