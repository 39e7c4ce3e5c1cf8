# Domain-induced budding of a closed vesicle (Lipowsky 1992; Julicher & Lipowsky 1993, 1996): a
# domain of 10 % of the area (the coat, at the first pole, C0 = 0 on both sides: it differs from
# the rest only by the line tension tau at its edge, the energy 2 pi r(a_e) tau) on a prolate of
# reduced volume 0.85, tau scanned upward until the neck is 2 nm. The domain is pulled in smoothly
# (no jump, no hysteresis): a neck (an interior minimum of r) forms at tau = 9.37 pN (L / xi = 3.7,
# xi = kappa / tau, A_domain = pi L^2), 2 nm at 13.61 pN (L / xi = 5.4, tau sqrt(A_domain) / kappa
# = 9.5), closing near 15.2 pN (extrapolated: L / xi ~ 6.0); the spherical-cap estimate puts the
# closed bud below the flat domain at L / xi = 4 and the flat domain's instability at 8
# (docs/vesicles.md, "Domain-induced budding on a vesicle").
name: vesicle, domain-induced budding by line tension
geometry: vesicle
vesicle: {area: 125663.706, reduced_volume: 0.85, start_shape: prolate}   # R0 = 100 nm
membrane: {bending_rigidity: 320.0}                                   # k = 2 kappa, kappa = 160 pN nm
coat: {area: 12566.3706, spontaneous_curvature: 0.0}                  # the domain: 10 % of A, L = 63.2 nm
mesh: {intervals: 240}                                               # the closing neck takes many nodes
# a fixed mesh (for speed, 11 s) promises what it meets: error estimates 5e-8 (median) .. 7e-5 (the
# closing neck); without mesh.intervals the control refines (at 1e-8: 640-1536 intervals, 12x the
# time, down to its round-off floor of 5e-7 at the 2 nm neck)
solver: {accuracy: 1.0e-4}
scan: {parameter: coat.line_tension, start: 0.0, stop: 20.0, steps: 41, stop_when: {neck_radius_below: 2.0}}
