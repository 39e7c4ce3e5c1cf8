# Hassinger et al. (2017) fig:pull B and fig:FvsZpA0 B: hold the tip at Z = -200 nm by a coat pull
# while the coat grows; the force needed falls slightly.
name: grow the coat while a pull holds the tip at -200 nm
membrane: {bending_rigidity: 320, tension: 0.02, patch_radius: 400}
coat: {area: 17593, spontaneous_curvature: 0.02, edge_sharpness: 20}
load: {type: coat_pull, control: tip_depth, value: -200}
scan: {parameter: coat.area, start: 17593, stop: 25000, steps: 31, stop_when: {neck_radius_below: 5}}
output: {dir: results/pull-hold-grow-coat}
