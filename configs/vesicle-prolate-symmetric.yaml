# Prolate-1 at c0 = 2 C R0 = 2.4 (Seifert, Berndl & Lipowsky 1991, Fig. 11) held up-down symmetric
# (vesicle.symmetric), traced (scan.method: trace, the area difference held) from v = 0.75 down
# past C1^pear (v = 0.7149, where the free prolate-1 becomes a saddle to the pear), through its
# fold in v (M^pro: v = 0.704489, e = 0.06714; SBL 0.705, 0.068) and up the unstable branch beyond
# it to a closing waist near v = 1/sqrt 2, where the trace stalls (docs/vesicles.md, "Prolate-1
# through M^pro"). ~20 s. Prolate-2 (the symmetric dumbbell below M^pro, up to the two-sphere
# limit): --set scan.start=0.69 --set scan.stop=0.75.
name: vesicle, c0 = 2.4, prolate-1 held symmetric through M^pro
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.75, start_shape: prolate, symmetric: true}
membrane: {spontaneous_curvature: 0.012}                              # c0 = 2 C R0 = 2.4
mesh: {intervals: 120}
solver: {accuracy: 1.0e-6}
scan: {parameter: vesicle.reduced_volume, start: 0.75, stop: 0.69, steps: 13, method: trace}
