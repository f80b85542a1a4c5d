# Table 3, parameter III (the most damped set).
name: param_iii
k_p: [-2.0, -2.0, -3.0]
k_d: [-0.25, -0.25, -0.35]
residual_limit: 0.5
