# Hassinger et al. (2017) fig:tensionComp C (and fig:HvsA0, fig:eVsCarea A, fig:energy): a coat
# of C0 = 0.02 1/nm grows at high tension (0.2 pN/nm); the membrane stays nearly flat.
name: coat growth at high tension (0.2 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.2, pressure: 0.0, patch_radius: 400}
coat: {area: 500, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: coat.area, start: 500, stop: 31416, steps: 120, stop_when: {neck_radius_below: 5}}
output: {dir: results/coat-growth-high-tension}
