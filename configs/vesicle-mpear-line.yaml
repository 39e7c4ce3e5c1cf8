# M^pear, the pear branch's fold in v (Seifert, Berndl & Lipowsky 1991, Figs. 11 and 13), as a
# line in the (v, c0) plane from one sweep: the pear traced in v (scan.method: trace, the
# vesicle's area difference held; configs/vesicle-pear-trace.yaml) at c0 = 2 C R0 = 2.4 and 3.3
# (sweep.x over C), and the fold line (sweep.fold_curves: casmem.fold_curve in C) from the first
# case whose trace found the fold, c0 = 2.4 (v = 0.8016), to the last sweep.x value, c0 = 3.3
# (v = 0.9142). The pear at v = 0.75 exists only below c0 ~ 3 (L^pear: its neck closes at
# v = 0.7458 at c0 = 3, 0.7974 at 3.3), so the c0 = 3.3 case fails from this start, and is kept as
# such; the fold line does not need it. Writes fold_lines.csv/json and phase_diagram.png.
name: vesicle M^pear line
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.75, start_shape: pear}
mesh: {intervals: 160}
scan: {parameter: vesicle.reduced_volume, start: 0.75, stop: 0.85, steps: 21, method: trace}
solver: {error_every: 0}
sweep:
  x: {key: membrane.spontaneous_curvature, start: 0.012, stop: 0.0165, steps: 2}
  fold_curves: true
  workers: 2
