# Stomatocytes at c0 = 0 (Seifert, Berndl & Lipowsky 1991): a vesicle with an invagination hanging
# inside it on a neck, from two nested spheres (vesicle.start_shape: stomatocyte), continued up in
# v. The neck opens as v grows, and the branch ends at a fold near v = 0.661, where continuation
# traces the jump (held area difference) onto the oblate branch. Below v ~ 0.591 it is the lowest
# of the three branches (vesicle-oblate.yaml).
name: vesicle, c0 = 0, stomatocytes
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.5, start_shape: stomatocyte}
mesh: {intervals: 160}
# a fixed mesh (for speed) promises what it meets: its rows' error estimates are 2e-8..5e-7
solver: {accuracy: 1.0e-6}
scan: {parameter: vesicle.reduced_volume, start: 0.5, stop: 0.7, steps: 41}
