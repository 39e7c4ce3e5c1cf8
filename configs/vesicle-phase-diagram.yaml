# The (v, c0) plane of the spontaneous-curvature model (Seifert, Berndl & Lipowsky 1991): one case
# per reduced spontaneous curvature c0 = 2 C R0 (sweep.x: membrane.spontaneous_curvature, in 1/nm
# at R0 = 100 nm) and branch (sweep.branches: the prolate and oblate continued down in v from
# 0.99, the stomatocyte up from nested spheres at v = 0.56), each continued in v. `casmem sweep`
# writes where two branches have equal energy (lines.csv: D^{pro/obl}, D^{sto}), each case's e(v)
# (branches.png) and the diagram with the limit lines L^pear, L^sto (phase_diagram.png).
# scripts/vesicle_phase_diagram.py adds the pear branches and the located lines (docs/vesicles.md).
name: vesicle phase diagram
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.99, start_shape: prolate}
mesh: {intervals: 160}
scan: {parameter: vesicle.reduced_volume, start: 0.99, stop: 0.5, steps: 50, stop_when: {neck_radius_below: 2.0}}
solver: {error_every: 0}
sweep:
  x: {key: membrane.spontaneous_curvature, start: -0.005, stop: 0.005, steps: 5}
  branches:
    prolate: {vesicle.start_shape: prolate}
    oblate: {vesicle.start_shape: oblate}
    # from v = 0.56: at c0 = -0.5 the nested spheres at v = 0.5 start with a neck below 2 nm
    stomatocyte: {vesicle.start_shape: stomatocyte, vesicle.reduced_volume: 0.56, scan.start: 0.56,
                  scan.stop: 0.8, scan.steps: 25}
  workers: 2
