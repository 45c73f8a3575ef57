# The paper's Fig. 4, upper curve: eps = 1.5e-4 (5.8 s/day between the clocks; the paper
# prints 2.9), alpha = 7e-4, phase noise rho = 0.093, clock 2 starting t0 = 0.8*pi ahead.
# omega_1 = omega + eps (the faster clock), omega_2 = omega - eps, omega = 4.48799 rad/s.
/**:
  ros__parameters:
    mu: 0.00254
    h: 0.032
    alpha: 0.0007
    noise: 0.093
    seed: 1
clock_1:
  ros__parameters:
    omega: 4.48814
    initial_phase: 0.0
clock_2:
  ros__parameters:
    omega: 4.48784
    initial_phase: 2.5132741228718345
photogate:
  ros__parameters:
    gate: 0.0
    timing_uncertainty: 0.001
