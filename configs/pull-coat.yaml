# Hassinger et al. (2017) fig:pull A and fig:FvsZpA0 A: a coat of 17,593 nm^2 at 0.02 pN/nm pulled
# uniformly over the coat toward -z, from its free tip depth (about -118 nm) to -200 nm.
# The pull is the multiplier of the coat's mean-height constraint; the tip depth is met
# by a secant search over that mean height.
name: coat pull to a tip depth of -200 nm
membrane: {bending_rigidity: 320, tension: 0.02, patch_radius: 400}
coat: {area: 17593, spontaneous_curvature: 0.02, edge_sharpness: 20}
load: {type: coat_pull, control: tip_depth, value: -120}
scan: {parameter: load.value, start: -120, stop: -200, steps: 41}
output: {dir: results/pull-coat}
