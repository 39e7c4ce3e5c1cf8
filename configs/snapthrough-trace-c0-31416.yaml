# Hassinger et al. (2017) fig:endoCurv: C0 grows on a 31,416 nm^2 coat (about a clathrin-coated
# vesicle's area) at 0.02 pN/nm, traced (scan.method: trace). The open branch ends at a fold
# near C0 = 0.01715 1/nm, the closed branch at 0.01320 1/nm; the paper's U and Omega shapes at
# C0 = 0.015 1/nm are the open and closed points of this bistable range.
name: snapthrough in C0 traced at 0.02 pN/nm (31,416 nm^2 coat)
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 31416, spontaneous_curvature: 0.005, edge_sharpness: 20}
scan: {parameter: coat.spontaneous_curvature, start: 0.005, stop: 0.05, steps: 60, method: trace,
       stop_when: {neck_radius_below: 5}}
output: {dir: results/snapthrough-trace-c0-31416}
