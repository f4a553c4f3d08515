# RABBIT: the five-link planar biped with point feet (Chevallereau et al. 2003).
# Floating base at the hip: q = (x, y, torso_pitch, stance_hip, stance_knee, swing_hip, swing_knee).
# Frames: torso frame at the hip pointing up (+y along the torso); femur and tibia frames at their
# proximal joint pointing down (-y along the link). All angles zero = standing straight up.
format: gaitopt-model/1
name: rabbit
description: >
  Five-link planar biped RABBIT: torso, two femurs, two tibias; four actuated joints (hips and
  knees) and an unactuated point-foot stance. Mass and geometry from Table 1 of the RABBIT paper.
sources:
  chevallereau2003: >-
    C. Chevallereau, G. Abba, Y. Aoustin, F. Plestan, E. R. Westervelt, C. Canudas-de-Wit,
    J. W. Grizzle, "RABBIT: a testbed for advanced control theory", IEEE Control Systems Magazine
    23(5):57-79, 2003, Table 1
  westervelt2003: >-
    E. R. Westervelt, J. W. Grizzle, D. E. Koditschek, "Hybrid zero dynamics of planar biped
    walkers", IEEE Trans. Automatic Control 48(1):42-56, 2003
gravity: {value: 9.81, unit: m/s^2, source: "assumed: standard gravity"}
ground_slope: {value: 0.0, unit: rad, source: "assumed: level ground"}
base:
  link: torso
  type: floating
  coordinates: [x, y, torso_pitch]
links:
  torso:
    description: torso with the hip housing; frame at the hip
    mass: {value: 12.0, unit: kg, source: chevallereau2003}
    inertia: {value: 1.33, unit: kg*m^2, source: chevallereau2003}
    length: {value: 0.625, unit: m, source: chevallereau2003}
    com: {value: [0.0, 0.24], unit: m, source: "chevallereau2003, 0.24 m above the hip"}
    points:
      hip: {value: [0.0, 0.0], unit: m, source: "assumed: torso frame placed at the hip joint"}
      head: {value: [0.0, 0.625], unit: m, source: "chevallereau2003, torso length"}
  stance_femur:
    parent: torso
    joint:
      name: stance_hip
      at: hip
      limits: {lower: -120, upper: 120, unit: deg, source: "assumed: hip range of the gait search"}
      torque_limit: {value: 150.0, unit: N*m, source: "assumed: RABBIT motor/gearbox peak"}
    mass: {value: 6.8, unit: kg, source: chevallereau2003}
    inertia: {value: 0.47, unit: kg*m^2, source: chevallereau2003}
    length: {value: 0.4, unit: m, source: chevallereau2003}
    com: {value: [0.0, -0.11], unit: m, source: "chevallereau2003, 0.11 m below the hip"}
    points:
      stance_knee_point: {value: [0.0, -0.4], unit: m, source: "chevallereau2003, femur length"}
  stance_tibia:
    parent: stance_femur
    joint:
      name: stance_knee
      at: stance_knee_point
      limits: {lower: -120, upper: 5, unit: deg, source: "assumed: knee flexion is negative here; no hyperextension"}
      torque_limit: {value: 150.0, unit: N*m, source: "assumed: RABBIT motor/gearbox peak"}
    mass: {value: 3.2, unit: kg, source: chevallereau2003}
    inertia: {value: 0.20, unit: kg*m^2, source: chevallereau2003}
    length: {value: 0.4, unit: m, source: chevallereau2003}
    com: {value: [0.0, -0.24], unit: m, source: "chevallereau2003, 0.24 m below the knee"}
    points:
      stance_foot: {value: [0.0, -0.4], unit: m, source: "chevallereau2003, tibia length"}
  swing_femur:
    parent: torso
    joint:
      name: swing_hip
      at: hip
      limits: {lower: -120, upper: 120, unit: deg, source: "assumed: hip range of the gait search"}
      torque_limit: {value: 150.0, unit: N*m, source: "assumed: RABBIT motor/gearbox peak"}
    mass: {value: 6.8, unit: kg, source: chevallereau2003}
    inertia: {value: 0.47, unit: kg*m^2, source: chevallereau2003}
    length: {value: 0.4, unit: m, source: chevallereau2003}
    com: {value: [0.0, -0.11], unit: m, source: "chevallereau2003, 0.11 m below the hip"}
    points:
      swing_knee_point: {value: [0.0, -0.4], unit: m, source: "chevallereau2003, femur length"}
  swing_tibia:
    parent: swing_femur
    joint:
      name: swing_knee
      at: swing_knee_point
      limits: {lower: -120, upper: 5, unit: deg, source: "assumed: knee flexion is negative here; no hyperextension"}
      torque_limit: {value: 150.0, unit: N*m, source: "assumed: RABBIT motor/gearbox peak"}
    mass: {value: 3.2, unit: kg, source: chevallereau2003}
    inertia: {value: 0.20, unit: kg*m^2, source: chevallereau2003}
    length: {value: 0.4, unit: m, source: chevallereau2003}
    com: {value: [0.0, -0.24], unit: m, source: "chevallereau2003, 0.24 m below the knee"}
    points:
      swing_foot: {value: [0.0, -0.4], unit: m, source: "chevallereau2003, tibia length"}
inputs:
  robot: [stance_hip, stance_knee, swing_hip, swing_knee]
  human: []
contacts:
  point_foot:
    kind: point_foot
    constraints:
      - {point: stance_foot, axes: [x, y]}
  swing_point_foot:
    kind: point_foot
    constraints:
      - {point: swing_foot, axes: [x, y]}
domains:
  - name: single_support
    contact: point_foot
    guard: {kind: point_height, point: swing_foot}
    reset: {impact: swing_point_foot, relabel: true, reframe: stance_foot}
relabel:
  pairs:
    - [stance_femur, swing_femur]
    - [stance_tibia, swing_tibia]
