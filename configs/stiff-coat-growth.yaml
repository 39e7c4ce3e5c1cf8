# Hassinger et al. (2017) fig:stiffCoat (supplement): a stiff coat (k_coat = 2400 pN nm,
# 7.5 x the bare 320 pN nm) grows at 0.02 pN/nm. The paper reports a small snapthrough between
# 19,083 and 19,171 nm^2 with a ~75 kBT gap. casmem, an energy minimizer (the rigidity-gradient
# terms of the shape equations are built in), finds a smooth evolution to the 5 nm neck, no fold;
# the shape equations with the dk/da terms agree. Without them (the paper's listed equations,
# casmem.verify.bvp rigidity_gradient=False) H(0) is ~15 % lower and A(H(0)) has a near-flat
# inflection near 19,070 nm^2, where the paper's fold is (README, "Paper scenes").
name: stiff coat growth at intermediate tension (0.02 pN/nm, k_coat 2400 pN nm)
membrane: {bending_rigidity: 320, tension: 0.02, pressure: 0.0, patch_radius: 400}
coat: {area: 500, spontaneous_curvature: 0.02, bending_rigidity: 2400, edge_sharpness: 20}
scan: {parameter: coat.area, start: 500, stop: 31416, steps: 120, stop_when: {neck_radius_below: 5}}
output: {dir: results/stiff-coat-growth}
