# The stiff coat of fig:stiffCoat (k_coat = 2400 pN nm, 0.02 pN/nm), traced (scan.method: trace):
# every point is stable from 10,000 nm^2 towards the closing neck; no fold where the paper
# reports its snapthrough (19,083-19,171 nm^2). Near closure (neck ~6 nm) the tracer's collar
# control reports a turning point that moves with the mesh and stops there, while plain
# continuation (stiff-coat-growth.yaml) passes smoothly to the 5 nm neck: a limitation of the
# tracer's control there, not a fold (README, "Paper scenes").
name: stiff coat traced at intermediate tension (0.02 pN/nm, k_coat 2400 pN nm)
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 10000, spontaneous_curvature: 0.02, bending_rigidity: 2400, edge_sharpness: 20}
scan: {parameter: coat.area, start: 10000, stop: 31416, steps: 120, method: trace,
       stop_when: {neck_radius_below: 5}}
output: {dir: results/stiff-coat-trace}
