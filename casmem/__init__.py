"""casmem: equilibrium shapes of coated axisymmetric membrane buds by direct-collocation
energy minimization (CasADi + IPOPT)."""
__version__ = "0.1.0"
