# Calibrated by huygens-rig calibrate from examples/calibration_recording.csv
# eps = 0.0007407 [-0.0004933, 0.002296], alpha = 0.002269 [0, 0.002949], rho = 0.0926 (95 % intervals: calibration.json)
/**:
  ros__parameters:
    mu: 0.00254
    h: 0.032
    alpha: 0.0022685185185185187
    noise: 0.09259944573899832
    seed: 1
clock_1:
  ros__parameters:
    omega: 4.487861587062166
    initial_phase: 0.0
clock_2:
  ros__parameters:
    omega: 4.486380105580683
    initial_phase: 2.4755761548218334
photogate:
  ros__parameters:
    gate: 0.0
    timing_uncertainty: 0.0025618115843401863
