# 8-DoF sagittal human-exoskeleton biped of the total energy shaping paper (Lv, Lin, Gregg 2021),
# also used by the centroidal-momentum shaping paper.
#
# q = (p_x, p_y, phi, theta_a, theta_k, theta_h, theta_sk, theta_sa): the tree is rooted at the
# stance foot, whose frame sits at the heel with its x axis along the sole towards the toe, so
# (p_x, p_y) is the stance heel and phi the sole's angle (phi = slope when the foot is flat).
# Joint angles are relative (child frame angle - parent frame angle), counter-clockwise positive:
#   theta_a: stance shank vs stance foot (0 = shank perpendicular to the sole)
#   theta_k: stance thigh vs stance shank; theta_h: swing thigh vs stance thigh
#   theta_sk: swing shank vs swing thigh;  theta_sa: swing foot vs swing shank
# Link frames: shank and thigh frames have +y along the link towards the hip (stance side: frame at
# the distal joint; swing side: frame at the proximal joint); both foot frames have +x along the
# sole. Mirrored links share orientation conventions, which the leg relabelling relies on.
# The upper-body (hip) mass is a point mass at the hip joint.
# Sign conventions of the paper's joint angles are not stated in its text; the impedance
# equilibria below are the paper's numbers, used as given in gaitopt's convention.
# The paper's slope gamma is used as ground_slope (positive = ground rising along +x).
format: gaitopt-model/1
name: exo8
description: >
  Sagittal human-exoskeleton biped (bilateral exoskeleton): stance foot with heel and toe, shanks,
  thighs, upper body lumped at the hip, swing foot. Five exoskeleton inputs and five human inputs
  through the same B. One step: heel contact -> (flat-foot impact) flat foot -> (heel-to-toe
  pivot) toe contact -> (swing-heel impact, relabel) next step, as in Sec. V-B of the paper.
sources:
  lv2021: >-
    G. Lv, J. Lin, R. D. Gregg, "Trajectory-free control of lower-limb exoskeletons through
    underactuated total energy shaping", IEEE Access 9:95427-95443, 2021, Table 2
  winter2009: >-
    D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley, 2009,
    Table 4.1 (segment COM and radius of gyration ratios) and Fig. 4.1 (segment lengths / height)
gravity: {value: 9.81, unit: m/s^2, source: "assumed: standard gravity"}
ground_slope: {value: 0.095, unit: rad, source: "lv2021, slope angle gamma"}
base:
  link: stance_foot
  type: floating
  coordinates: [p_x, p_y, phi]
links:
  stance_foot:
    description: stance foot; frame at the heel, x along the sole
    mass: {value: 1.0, unit: kg, source: "lv2021, foot mass m_f"}
    inertia: {value: 0.009025, unit: kg*m^2, source: "derived: winter2009 foot radius of gyration 0.475 x foot length 0.2 m, I = m (0.475 l_f)^2"}
    length: {value: 0.2, unit: m, source: "lv2021, foot length l_f"}
    com: {value: [0.135, 0.034], unit: m, source: "assumed: winter2009 foot COM at 0.50 of the ankle-to-toe segment"}
    points:
      stance_heel: {value: [0.0, 0.0], unit: m, source: "assumed: foot frame placed at the heel"}
      stance_toe: {value: [0.2, 0.0], unit: m, source: "lv2021, foot length l_f"}
      stance_ankle: {value: [0.07, 0.068], unit: m, source: "derived: x = heel length l_a (lv2021); y = ankle height 0.039 H (winter2009) with H = l_t / 0.245 = 1.747 m"}
  stance_shank:
    parent: stance_foot
    joint:
      name: theta_a
      at: stance_ankle
      limits: {lower: -90, upper: 90, unit: deg, source: "lv2021, joint range [-pi/2, pi/2] of the positive-definiteness search"}
    mass: {value: 4.053, unit: kg, source: "lv2021, shank mass m_s"}
    inertia: {value: 0.0369, unit: kg*m^2, source: "lv2021, shank moment of inertia I_s"}
    length: {value: 0.428, unit: m, source: "lv2021, shank length l_s"}
    com: {value: [0.0, 0.242676], unit: m, source: "derived: winter2009 leg COM 0.433 l_s from the knee, i.e. 0.567 l_s above the ankle"}
    points:
      stance_knee: {value: [0.0, 0.428], unit: m, source: "lv2021, shank length l_s"}
  stance_thigh:
    parent: stance_shank
    joint:
      name: theta_k
      at: stance_knee
      limits: {lower: -90, upper: 90, unit: deg, source: "lv2021, joint range [-pi/2, pi/2] of the positive-definiteness search"}
    mass: {value: 9.457, unit: kg, source: "lv2021, thigh mass m_t"}
    inertia: {value: 0.1995, unit: kg*m^2, source: "lv2021, thigh moment of inertia I_t"}
    length: {value: 0.428, unit: m, source: "lv2021, thigh length l_t"}
    com: {value: [0.0, 0.242676], unit: m, source: "derived: winter2009 thigh COM 0.433 l_t from the hip, i.e. 0.567 l_t above the knee"}
    points:
      hip: {value: [0.0, 0.428], unit: m, source: "lv2021, thigh length l_t"}
    point_masses:
      upper_body:
        at: hip
        mass: {value: 31.73, unit: kg, source: "lv2021, hip mass m_h (upper body lumped at the hip)"}
  swing_thigh:
    parent: stance_thigh
    joint:
      name: theta_h
      at: hip
      limits: {lower: -90, upper: 90, unit: deg, source: "lv2021, joint range [-pi/2, pi/2] of the positive-definiteness search"}
    mass: {value: 9.457, unit: kg, source: "lv2021, thigh mass m_t"}
    inertia: {value: 0.1995, unit: kg*m^2, source: "lv2021, thigh moment of inertia I_t"}
    length: {value: 0.428, unit: m, source: "lv2021, thigh length l_t"}
    com: {value: [0.0, -0.185324], unit: m, source: "derived: winter2009 thigh COM 0.433 l_t below the hip"}
    points:
      swing_knee: {value: [0.0, -0.428], unit: m, source: "lv2021, thigh length l_t"}
  swing_shank:
    parent: swing_thigh
    joint:
      name: theta_sk
      at: swing_knee
      limits: {lower: -90, upper: 90, unit: deg, source: "lv2021, joint range [-pi/2, pi/2] of the positive-definiteness search"}
    mass: {value: 4.053, unit: kg, source: "lv2021, shank mass m_s"}
    inertia: {value: 0.0369, unit: kg*m^2, source: "lv2021, shank moment of inertia I_s"}
    length: {value: 0.428, unit: m, source: "lv2021, shank length l_s"}
    com: {value: [0.0, -0.185324], unit: m, source: "derived: winter2009 leg COM 0.433 l_s below the knee"}
    points:
      swing_ankle: {value: [0.0, -0.428], unit: m, source: "lv2021, shank length l_s"}
  swing_foot:
    parent: swing_shank
    joint:
      name: theta_sa
      at: swing_ankle
      limits: {lower: -90, upper: 90, unit: deg, source: "lv2021, joint range [-pi/2, pi/2] of the positive-definiteness search"}
    mass: {value: 1.0, unit: kg, source: "lv2021, foot mass m_f"}
    inertia: {value: 0.009025, unit: kg*m^2, source: "derived: winter2009 foot radius of gyration 0.475 x foot length 0.2 m, I = m (0.475 l_f)^2"}
    length: {value: 0.2, unit: m, source: "lv2021, foot length l_f"}
    com: {value: [0.065, -0.034], unit: m, source: "assumed: winter2009 foot COM at 0.50 of the ankle-to-toe segment (same body as the stance foot, frame at the ankle)"}
    points:
      swing_heel: {value: [-0.07, -0.068], unit: m, source: "derived: heel length l_a (lv2021) and ankle height 0.068 m, seen from the ankle"}
      swing_toe: {value: [0.13, -0.068], unit: m, source: "derived: l_f - l_a ahead of the ankle (lv2021), ankle height 0.068 m"}
inputs:
  robot: [theta_a, theta_k, theta_h, theta_sk, theta_sa]
  human: [theta_a, theta_k, theta_h, theta_sk, theta_sa]
human_impedance:
  theta_a:
    stiffness: {value: 546.75, unit: N*m/rad, source: "lv2021, stance ankle K_pa"}
    damping: {value: 21.257, unit: N*m*s/rad, source: "lv2021, stance ankle K_da"}
    equilibrium: {value: 0.01, unit: rad, source: "lv2021, stance ankle equilibrium"}
  theta_k:
    stiffness: {value: 546.75, unit: N*m/rad, source: "lv2021, stance knee K_pk"}
    damping: {value: 21.278, unit: N*m*s/rad, source: "lv2021, stance knee K_dk"}
    equilibrium: {value: -0.05, unit: rad, source: "lv2021, stance knee equilibrium"}
  theta_h:
    stiffness: {value: 182.25, unit: N*m/rad, source: "lv2021, hip K_ph"}
    damping: {value: 35.1, unit: N*m*s/rad, source: "lv2021, hip K_dh"}
    equilibrium: {value: -0.5, unit: rad, source: "lv2021, hip equilibrium"}
  theta_sk:
    stiffness: {value: 182.258, unit: N*m/rad, source: "lv2021, swing knee K_psk"}
    damping: {value: 18.9, unit: N*m*s/rad, source: "lv2021, swing knee K_dsk"}
    equilibrium: {value: 0.2, unit: rad, source: "lv2021, swing knee equilibrium"}
  theta_sa:
    stiffness: {value: 182.25, unit: N*m/rad, source: "lv2021, swing ankle K_psa"}
    damping: {value: 0.81, unit: N*m*s/rad, source: "lv2021, swing ankle K_dsa"}
    equilibrium: {value: -0.25, unit: rad, source: "lv2021, swing ankle equilibrium"}
contacts:
  heel:
    kind: heel
    constraints:
      - {point: stance_heel, axes: [x, y]}
  flat_foot:
    kind: flat_foot
    constraints:
      - {point: stance_heel, axes: [x, y]}
      - {link_angle: stance_foot}
  toe:
    kind: toe
    constraints:
      - {point: stance_toe, axes: [x, y]}
  swing_heel_strike:
    kind: heel
    constraints:
      - {point: swing_heel, axes: [x, y]}
domains:
  - name: heel_contact
    contact: heel
    guard: {kind: point_height, point: stance_toe}
    reset: {impact: flat_foot}
  - name: flat_foot
    contact: flat_foot
    guard: {kind: cop_reaches, point: stance_toe}
    reset: {reframe: stance_toe}
  - name: toe_contact
    contact: toe
    guard: {kind: point_height, point: swing_heel}
    reset: {impact: swing_heel_strike, relabel: true, reframe: stance_heel}
relabel:
  pairs:
    - [stance_foot, swing_foot]
    - [stance_shank, swing_shank]
    - [stance_thigh, swing_thigh]
