# Hassinger et al. (2017) fig:c0tensionComp D-F: a coat of 31,416 nm^2 (a clathrin-coated
# vesicle) whose spontaneous curvature grows at low tension; the bud closes smoothly.
name: coat curvature growth at low tension (0.002 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.002, patch_radius: 400}
coat: {area: 31416, spontaneous_curvature: 0.001, edge_sharpness: 20}
scan: {parameter: coat.spontaneous_curvature, start: 0.001, stop: 0.04, steps: 79, stop_when: {neck_radius_below: 5}}
output: {dir: results/coat-curvature-low-tension}
