# A small rabbit library for the tests: three speeds, coarse grid.
format: gaitopt-run/1
name: rabbit_small
model: ../../configs/models/rabbit.yaml
gait:
  bezier_degree: 4
  step_length_m: {min: 0.1, max: 0.5}
  retraction: false
  min_normal_force_N: 10.0
transcription:
  method: hermite_simpson
  n_intervals: 10
library:
  speeds_mps: [0.4, 0.5, 0.6]
  seed_speed_mps: 0.5
checks:
  dynamics_tol: 5.0e-3
