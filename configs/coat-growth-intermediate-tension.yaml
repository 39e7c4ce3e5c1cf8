# Hassinger et al. (2017) fig:snapthrough A (and fig:energy, fig:pull C-D): a coat of
# C0 = 0.02 1/nm grows at intermediate tension (0.02 pN/nm); the open (U) branch ends at a fold
# near 20,084 nm^2 (the paper: between 20,065 and 20,105) and the bud snaps closed.
name: coat growth at intermediate tension (0.02 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 500, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: coat.area, start: 500, stop: 31416, steps: 120, stop_when: {neck_radius_below: 5}}
output: {dir: results/coat-growth-intermediate-tension}
