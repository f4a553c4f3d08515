# Heel-flat-toe walking of the 8-DoF human-exoskeleton biped (total energy shaping paper), near
# 1 m/s, on the model's slope. Three domains per step, each with its own grid: heel contact
# (underactuated by one: five joint outputs), flat foot (fully actuated: hip velocity plus four
# joint outputs), toe contact (five joint outputs). The exoskeleton supplies all joint torque
# (the human inputs act through the same B; here they are held at zero).
format: gaitopt-run/1
name: exo8
model: ../models/exo8.yaml
gait:
  bezier_degree: 4
  hip_point: hip
  outputs: {positions: [theta_a, theta_k, theta_h, theta_sk, theta_sa]}
  domains:
    heel_contact: {n_intervals: 6, time_fraction: 0.15}
    flat_foot:
      n_intervals: 12
      time_fraction: 0.55
      outputs: {positions: [theta_k, theta_h, theta_sk, theta_sa], velocity: true}
    toe_contact: {n_intervals: 8, time_fraction: 0.30}
  human_torque: zero
  cost: torque_squared
  step_duration_s: {min: 0.4, max: 1.0}
  step_length_m: {min: 0.3, max: 0.9}
  clearance: {point: swing_toe, domain: flat_foot, height_m: 0.02}
  retraction: false
  friction_coefficient: 0.8
  min_normal_force_N: 20.0
  zmp_margin_m: 0.01
  # the flat-foot domain keeps the stance toe (held through the foot angle) at height >= 0 at
  # every node: without it the seed converges to a gait whose re-integration misses by 2.2 %
  held_sole_heights: true
transcription:
  method: hermite_simpson
library:
  speeds_mps: [0.9, 1.0, 1.1]
  seed_speed_mps: 1.0
checks:
  # The per-domain grids are coarse (6/12/8 intervals; finer grids did not converge within 500
  # iterations from the initial guess): each interval's re-integration error is accepted up to 1%
  # of its state component's range.
  dynamics_tol: 1.0e-2
solver:
  # The seed solve is sensitive to IPOPT's path (rounding included): with gaitopt's defaults (no
  # row scaling, METIS order, merged subexpressions) it stops at 500 iterations or converges to a
  # gait whose re-integration misses by 2.2 %; IPOPT's gradient-based scaling on the unmerged
  # expressions converges. With METIS' order it takes 137 iterations, 3.3-3.5 s; with MUMPS' own
  # (AMF) 173 iterations, 13.6 s, 8.7 s of it in 37 factorisations of up to 0.5 s each while
  # IPOPT regularises the Hessian by 1e5-1e12 (the same gaits, costs to 1e-7). The path is
  # chaotic: from 8 rounding-level perturbations of the initial guess (1e-13, relative) 2 are
  # accepted, at two optima (benchmarks/bench_seed_robustness.py; README).
  nlp_scaling: gradient-based
  pivot_order: metis
  cse: false
  # Warm steps start at a barrier of 1e-9 with bound pushes of 1e-6: at IPOPT's 1e-4 and 1e-3
  # the start is pushed off the neighbour's solution (a tight, ill-conditioned NLP: even a gait's
  # own primal-dual solution took 16-32 iterations, and 1 of 6 rounding-level perturbations of it
  # stopped at warm_max_iter); so they take 4-7 iterations, 0.10-0.16 s, instead of 14-32 and
  # 0.41-0.91 s, the same gaits (q to 2e-6, costs to 7e-8 relative); 0.8-1.2 m/s in 8.7 s
  # instead of 16.6 s (two restarts at 0.8 m/s).
  mu_init_warm: 1.0e-9
  warm_bound_push: 1.0e-6
