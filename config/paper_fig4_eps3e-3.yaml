# The paper's Fig. 4, lower curve: eps = 3e-3 (116 s/day), alpha = 7e-4, rho = 0.093.
# The exact model does not lock here (nor does the paper's own first-order condition:
# pi*h^2*eps/(4*alpha*mu) = 1.36 > 1); the delay climbs, lingering near phase opposition.
/**:
  ros__parameters:
    mu: 0.00254
    h: 0.032
    alpha: 0.0007
    noise: 0.093
    seed: 1
clock_1:
  ros__parameters:
    omega: 4.49099
    initial_phase: 0.0
clock_2:
  ros__parameters:
    omega: 4.48499
    initial_phase: 2.5132741228718345
photogate:
  ros__parameters:
    gate: 0.0
    timing_uncertainty: 0.001
