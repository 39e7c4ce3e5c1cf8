# Hassinger et al. (2017) fig:phase (phase diagram) and fig:cusp (supplement): the coat grows
# at every (lambda0, C0) of a grid; each case is classified closed / snapthrough / open.
# The base scene is given at the reference C0 = 0.02 1/nm; with sweep.scale_with_c0 every
# case scales coat areas by (0.02/C0)^2 and the patch radius by 0.02/C0 (the paper sized
# its phase-diagram patches by 1/C0), so the coat always grows to the area of a sphere of
# radius 1/C0. The 5 nm neck stop is not scaled. Run: casmem sweep configs/phase-diagram.yaml
name: phase diagram
membrane: {bending_rigidity: 320, pressure: 0.0, patch_radius: 400}
coat: {area: 500, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: coat.area, start: 500, stop: 31416, steps: 80, stop_when: {neck_radius_below: 5}}
sweep:
  tension: {start: 1.0e-4, stop: 1.0, steps: 7, spacing: log}
  spontaneous_curvature: {start: 0.0, stop: 0.05, steps: 6}
  scale_with_c0: true
  workers: 2
  backend: loky
output: {dir: results/phase-diagram}
