# RABBIT gait library: 10 speeds, step length free in [0.1, 0.5] m, Hermite-Simpson with 25 intervals, int |u|^2 dt.
format: gaitopt-run/1
name: rabbit
model: ../models/rabbit.yaml
gait:
  bezier_degree: 5
  hip_point: hip
  outputs: {positions: actuated_joints}
  cost: torque_squared
  step_length_m: {min: 0.1, max: 0.5}
  step_duration_s: {min: 0.2, max: 3.0}
  clearance: {height_m: 0.05}
  retraction: false
  friction_coefficient: 0.7
  min_normal_force_N: 10.0
transcription:
  method: hermite_simpson
  n_intervals: 25
  dynamics: implicit
solver:
  max_iter: 500
  tol: 1.0e-8
library:
  speeds_mps: [0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.75, 0.85, 0.95, 1.05]
  seed_speed_mps: 0.55
