import numpy as np
import pytest

from casmem.model import config as cfgmod
from casmem.model.scene import Scene
from casmem.solvers.scene_solver import SceneSolver


def make_scene(**flat):
    """A scene from dotted keys, e.g. make_scene(**{"membrane.tension": 0.02})."""
    return Scene(cfgmod.resolve({}, flat))


def solve(**flat):
    sc = make_scene(**flat)
    sol = SceneSolver(sc).solve(sc)
    assert sol.converged, sol.message
    return sc, sol


@pytest.fixture
def solve_scene():
    return solve
