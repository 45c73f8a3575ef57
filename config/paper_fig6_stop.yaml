# The paper's Fig. 6: closer clocks (eps = 1e-4), coupled, and clock 2 stopped at about
# period 148,000 while clock 1 runs on.  Run it with --periods 250000.  stop_mode "hold"
# is a hand on the pendulum; "run_down" lets the weight reach the floor instead.
/**:
  ros__parameters:
    mu: 0.00254
    h: 0.032
    alpha: 0.0007
    noise: 0.093
    seed: 6
clock_1:
  ros__parameters:
    omega: 4.48809
    initial_phase: 0.0
clock_2:
  ros__parameters:
    omega: 4.48789
    initial_phase: 2.5132741228718345
    stop_at_period: 148000
    stop_mode: hold
photogate:
  ros__parameters:
    gate: 0.0
    timing_uncertainty: 0.001
