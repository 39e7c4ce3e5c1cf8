# The snapthrough in spontaneous curvature (as fig:endoCurv, which uses 31,416 nm^2:
# snapthrough-trace-c0-31416.yaml): a 20,000 nm^2 coat at 0.02 pN/nm whose C0 grows.
# The traced curve folds at C0 near 0.02003 1/nm (open branch ends) and 0.01820 1/nm
# (closed branch ends); between them the unstable branch.
name: snapthrough in C0 traced at 0.02 pN/nm
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 20000, spontaneous_curvature: 0.005, edge_sharpness: 20}
scan: {parameter: coat.spontaneous_curvature, start: 0.005, stop: 0.05, steps: 60, method: trace,
       stop_when: {neck_radius_below: 5}}
output: {dir: results/snapthrough-trace-c0}
