# Budding at c0 = 2 C R0 = 3 (Seifert, Berndl & Lipowsky 1991, Fig. 13): the lower pear branch
# from v = 0.86 down as its neck closes, stopped at a 1.2 nm neck. The shape tends to the limit
# shape of two spheres joined at a point (r1 = 0.831, r2 = 0.557 R0, v = 0.7458, e = 0.0877:
# casmem.verify.closed_forms); the neck condition 1/r1 + 1/r2 = c0 is approached linearly in the
# neck radius (docs/vesicles.md), so the neck is already 1.4 nm at v = 0.80.
name: vesicle, c0 = 3, pear budding
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.86, start_shape: pear}
membrane: {spontaneous_curvature: 0.015}                              # c0 = 2 C R0 = 3
# the error control at 1e-6 (320-1536 intervals): a fixed mesh lands on spurious minima of the
# discrete model near the closing neck (240 intervals: a 2.7 nm 'neck' at v = 0.8025 between
# 1.56 and 1.39 nm; 384: a jump off the branch at 0.7925, the stop missed)
solver: {accuracy: 1.0e-6}
scan: {parameter: vesicle.reduced_volume, start: 0.86, stop: 0.78, steps: 33, stop_when: {neck_radius_below: 1.2}}
