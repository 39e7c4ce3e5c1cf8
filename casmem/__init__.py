"""casmem: equilibrium shapes of coated axisymmetric membrane buds by direct-collocation
energy minimization (CasADi + IPOPT).

    import casmem
    eq = casmem.solve("configs/coat-growth-low-tension.yaml", set={"coat.area": 10000})
    run = casmem.scan("configs/snapthrough-trace.yaml")
    report = casmem.check("results/coat-growth-low-tension")
    result = casmem.sweep("configs/phase-diagram.yaml", workers=2)

Energies follow W = k (H - C)^2 with k twice the usual kappa; units nm, pN, kBT.
"""
__version__ = "0.2.0"

from .api import ConfigError, check, scan, scene, solve, sweep          # noqa: E402
from .result import Equilibrium, Fold, Run                              # noqa: E402

__all__ = ["solve", "scan", "check", "sweep", "scene", "Equilibrium", "Fold", "Run", "ConfigError",
           "__version__"]
