# A short Fig. 6 for the example bag: the pair of config/paper_fig6_stop.yaml, with
# clock 2's escapement running down at period 1000 of 2000 (friction then stops it).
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
    stop_at_period: 1000
    stop_mode: run_down
photogate:
  ros__parameters:
    gate: 0.0
    timing_uncertainty: 0.001
