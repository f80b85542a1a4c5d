# Table 3, parameter I: proportional only (K_D = 0). Sign convention: docs/deviations.md.
name: param_i
k_p: [-2.0, -2.0, -3.0]
k_d: [0.0, 0.0, 0.0]
residual_limit: 0.5
