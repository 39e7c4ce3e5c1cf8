# Hassinger et al. (2017) fig:c0tensionComp C and fig:endoCurvHighTension (supplement): at
# high tension (0.2 pN/nm) even C0 = 0.04 1/nm leaves the 31,416 nm^2 coat open (no neck).
name: coat curvature growth at high tension (0.2 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.2, patch_radius: 400}
coat: {area: 31416, spontaneous_curvature: 0.001, edge_sharpness: 20}
scan: {parameter: coat.spontaneous_curvature, start: 0.001, stop: 0.04, steps: 40}
output: {dir: results/coat-curvature-high-tension}
