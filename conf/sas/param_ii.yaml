# Table 3, parameter II.
name: param_ii
k_p: [-2.0, -2.0, -3.0]
k_d: [-0.2, -0.2, -0.3]
residual_limit: 0.5
