# M^pro, prolate-1's fold in v (Seifert, Berndl & Lipowsky 1991, Figs. 11 and 13: at c0 = 2.4
# (0.705, 0.068), and the end of prolate-1 at c0 = 3, (0.707, 0.100)), as a line in the (v, c0)
# plane from one sweep: prolate-1 held up-down symmetric (vesicle.symmetric) and traced in v
# (configs/vesicle-prolate-symmetric.yaml) at c0 = 2 C R0 = 2.4 and 3.3 (sweep.x over C), and the
# fold line (sweep.fold_curves: casmem.fold_curve in C) from the first case's fold, c0 = 2.4
# (v = 0.704489), to the last sweep.x value, c0 = 3.3 (v = 0.7071065, just below 1/sqrt 2).
# Writes fold_lines.csv/json and phase_diagram.png (docs/vesicles.md, "The M^pro line").
name: vesicle M^pro line
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.75, start_shape: prolate, symmetric: true}
mesh: {intervals: 120}
scan: {parameter: vesicle.reduced_volume, start: 0.75, stop: 0.69, steps: 13, method: trace}
solver: {error_every: 0}
sweep:
  x: {key: membrane.spontaneous_curvature, start: 0.012, stop: 0.0165, steps: 2}
  fold_curves: true
  workers: 2
