# Hassinger et al. (2017) fig:alphaComp (supplement): the patch size (alpha_max = 50 ... 400, i.e. a flat
# radius of 200 ... 566 nm) barely changes the bud once alpha_max > ~200.
# lambda0 = 0.002 pN/nm, A_coat = 25,133 nm^2, C0 = 0.02 1/nm.
name: patch size study at low tension
membrane: {bending_rigidity: 320, tension: 0.002, patch_radius: 200}
coat: {area: 25133, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: membrane.patch_radius, start: 200, stop: 565.685, steps: 36}
output: {dir: results/patch-size-low-tension}
