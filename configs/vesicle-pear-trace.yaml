# Pears at c0 = 2 C R0 = 2.4 (Seifert, Berndl & Lipowsky 1991, Fig. 11), traced (scan.method:
# trace, the vesicle's area difference held): from a pear at v = 0.75 up the stable pear branch to
# its fold M^pear (v = 0.8016, e = 0.198), back down the unstable pear branch to where it meets the
# up-down symmetric prolate-1 (C1^pear, v ~ 0.715), and up prolate-1 (its maximum e = 0.1243 at
# v = 0.822) by free continuation.
name: vesicle, c0 = 2.4, pear branch traced
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.75, start_shape: pear}
membrane: {spontaneous_curvature: 0.012}                              # c0 = 2 C R0 = 2.4
mesh: {intervals: 160}
# a fixed mesh (for speed) promises what it meets: the traced rows' error estimates are 5e-9..3e-7
# (a trace's vesicle points are estimated, not refined)
solver: {accuracy: 1.0e-6}
scan: {parameter: vesicle.reduced_volume, start: 0.75, stop: 0.85, steps: 21, method: trace}
