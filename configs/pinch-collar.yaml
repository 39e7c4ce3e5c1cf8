# Hassinger et al. (2017) fig:squeeze (supplement): a pinch on a collar beside a 17,593 nm^2 coat at
# 0.02 pN/nm drives the bud from open to closed; the tip curvature is prescribed and the
# collar force is its multiplier. casmem's pinch is RADIAL (a dead load, conservative);
# the paper's is normal to the membrane (a follower load), so magnitudes differ.
name: collar pinch from the open towards the closed bud
membrane: {bending_rigidity: 320, tension: 0.02, patch_radius: 400}
coat: {area: 17593, spontaneous_curvature: 0.02, edge_sharpness: 20}
load: {type: collar_pinch, control: tip_curvature, value: 0.0172, band_width: 2000}
scan: {parameter: load.value, start: 0.0172, stop: 0.026, steps: 45, stop_when: {neck_radius_below: 5}}
output: {dir: results/pinch-collar}
