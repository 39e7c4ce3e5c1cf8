# Hassinger et al. (2017) fig:highTensionBigCoat (supplement): at high tension the coat can
# grow arbitrarily large (up to 2,513,274 nm^2) without a substantial deformation. Needs a
# larger patch (the paper does not state its own; 2,513,274 nm^2 exceeds a 400 nm patch).
name: large coat at high tension (0.2 pN/nm)
membrane: {bending_rigidity: 320, tension: 0.2, patch_radius: 1600}
coat: {area: 31416, spontaneous_curvature: 0.02, edge_sharpness: 20}
scan: {parameter: coat.area, start: 31416, stop: 2513274, steps: 40}
mesh: {intervals: 240}
output: {dir: results/large-coat-high-tension}
