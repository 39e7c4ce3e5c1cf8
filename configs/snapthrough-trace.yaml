# Hassinger et al. (2017) fig:snapthrough B at 0.02 pN/nm, traced: the whole S-curve of equilibria as the
# coat grows, the unstable branch included. The open (U) branch ends at a fold near
# 20,084 nm^2, the unstable branch runs back to the closed-branch fold near 17,376 nm^2, and
# the closed (Omega) branch then grows to the 5 nm neck. Every row has branch stable/unstable;
# run.json holds the folds and the energy barrier across the bistable range.
name: snapthrough traced at intermediate tension (0.02 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 10000, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: coat.area, start: 10000, stop: 31416, steps: 120, method: trace,
       stop_when: {neck_radius_below: 5}}
output: {dir: results/snapthrough-trace}
