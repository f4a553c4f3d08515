# Sagittal human-exoskeleton model for flat-footed HZD walking, after Agrawal et al. 2017.
#
# The paper's 3D model (Table I, 116.5 kg) is lumped into a planar tree with a floating base at the
# pelvis (frame at the hip joint, +y up):
#   pelvis  = human pelvis 7.84 + 2 x hip frontal 3.45 + 2 x hip transverse 0.75 = 16.24 kg
#   thigh   = hip link, sagittal plane 14.68 kg (per leg)
#   shank   = knee link 8.92 kg (per leg)
#   foot    = ankle sagittal 1.33 + ankle frontal 0.96 + toe link 0.63 = 2.92 kg (per leg)
#   torso   = human waist 26.94 + torso 13.35 = 40.29 kg (human torso pitch joint at the waist)
#   arms    = one arm 3.5 kg each, stance-side and swing-side arm pitch joints at the shoulder
# Total 116.57 kg (the paper rounds to 116.5). Lengths, COM positions and inertias are not in the
# paper: they come from Winter's anthropometric ratios for a 1.75 m subject, marked "derived".
# q = (x, y, pelvis_pitch, stance_hip, stance_knee, stance_ankle, swing_hip, swing_knee,
#      swing_ankle, torso_pitch, stance_arm, swing_arm); relative joint angles, counter-clockwise
# positive: hip flexion > 0, knee flexion < 0, ankle dorsiflexion > 0.
format: gaitopt-model/1
name: exo_flatfoot
description: >
  Planar human-exoskeleton for flat-footed walking: exoskeleton-actuated hips, knees and ankles;
  human torso pitch and two arm pitch joints (arms branch off the torso). One domain per step:
  flat-foot single support ended by a flat-foot strike of the swing foot (plastic impact) and a leg
  relabelling.
sources:
  agrawal2017: >-
    A. Agrawal, O. Harib, A. Hereid, S. Finet, M. Masselin, L. Praly, A. D. Ames, K. Sreenath,
    J. W. Grizzle, "First steps towards translating HZD control of bipedal robots to decentralized
    control of exoskeletons", IEEE Access 5:9919-9934, 2017, Table I
  winter2009: >-
    D. A. Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Wiley, 2009,
    Table 4.1 (segment COM and radius of gyration ratios) and Fig. 4.1 (segment lengths / height)
gravity: {value: 9.81, unit: m/s^2, source: "assumed: standard gravity"}
ground_slope: {value: 0.0, unit: rad, source: "assumed: level ground (the paper's gait library is for flat ground)"}
base:
  link: pelvis
  type: floating
  coordinates: [x, y, pelvis_pitch]
links:
  pelvis:
    description: pelvis with both hip frontal and transverse links; frame at the hip joint
    mass: {value: 16.24, unit: kg, source: "derived: agrawal2017 pelvis 7.84 + 2 x 3.45 + 2 x 0.75 kg"}
    inertia: {value: 0.0585, unit: kg*m^2, source: "assumed: block 0.2 m tall, radius of gyration 0.06 m"}
    length: {value: 0.1, unit: m, source: "assumed: hip joint to lumbar (waist) joint"}
    com: {value: [0.0, 0.05], unit: m, source: "assumed: midway between hip and waist"}
    points:
      hip: {value: [0.0, 0.0], unit: m, source: "assumed: pelvis frame placed at the hip joint"}
      waist: {value: [0.0, 0.1], unit: m, source: "assumed: hip joint to lumbar (waist) joint"}
  stance_thigh:
    parent: pelvis
    joint:
      name: stance_hip
      at: hip
      limits: {lower: -40, upper: 100, unit: deg, source: "assumed: exoskeleton hip range, flexion positive"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton hip actuator peak"}
    mass: {value: 14.68, unit: kg, source: "agrawal2017, hip link (sagittal plane)"}
    inertia: {value: 0.2819, unit: kg*m^2, source: "derived: winter2009 thigh radius of gyration 0.323 l, I = m (0.323 x 0.429)^2"}
    length: {value: 0.429, unit: m, source: "derived: winter2009 thigh length 0.245 H, H = 1.75 m"}
    com: {value: [0.0, -0.1857], unit: m, source: "derived: winter2009 thigh COM 0.433 l below the hip"}
    points:
      stance_knee_point: {value: [0.0, -0.429], unit: m, source: "derived: winter2009 thigh length 0.245 H"}
  stance_shank:
    parent: stance_thigh
    joint:
      name: stance_knee
      at: stance_knee_point
      limits: {lower: -120, upper: 5, unit: deg, source: "assumed: exoskeleton knee range, flexion negative"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton knee actuator peak"}
    mass: {value: 8.92, unit: kg, source: "agrawal2017, knee link"}
    inertia: {value: 0.1511, unit: kg*m^2, source: "derived: winter2009 leg radius of gyration 0.302 l, I = m (0.302 x 0.431)^2"}
    length: {value: 0.431, unit: m, source: "derived: winter2009 leg length 0.246 H, H = 1.75 m"}
    com: {value: [0.0, -0.1866], unit: m, source: "derived: winter2009 leg COM 0.433 l below the knee"}
    points:
      stance_ankle_point: {value: [0.0, -0.431], unit: m, source: "derived: winter2009 leg length 0.246 H"}
  stance_foot:
    parent: stance_shank
    joint:
      name: stance_ankle
      at: stance_ankle_point
      limits: {lower: -30, upper: 30, unit: deg, source: "assumed: exoskeleton ankle range"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton ankle actuator peak"}
    mass: {value: 2.92, unit: kg, source: "derived: agrawal2017 ankle sagittal 1.33 + ankle frontal 0.96 + toe 0.63 kg"}
    inertia: {value: 0.04661, unit: kg*m^2, source: "derived: winter2009 foot radius of gyration 0.475 l, I = m (0.475 x 0.266)^2"}
    length: {value: 0.266, unit: m, source: "derived: winter2009 foot length 0.152 H, H = 1.75 m"}
    com: {value: [0.103, -0.034], unit: m, source: "assumed: winter2009 foot COM at 0.50 of the ankle-to-toe segment"}
    points:
      stance_heel: {value: [-0.06, -0.068], unit: m, source: "derived: ankle height 0.039 H (winter2009); heel 0.06 m behind the ankle (assumed)"}
      stance_toe: {value: [0.206, -0.068], unit: m, source: "derived: foot length 0.266 m less the 0.06 m heel, ankle height 0.039 H (winter2009)"}
  swing_thigh:
    parent: pelvis
    joint:
      name: swing_hip
      at: hip
      limits: {lower: -40, upper: 100, unit: deg, source: "assumed: exoskeleton hip range, flexion positive"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton hip actuator peak"}
    mass: {value: 14.68, unit: kg, source: "agrawal2017, hip link (sagittal plane)"}
    inertia: {value: 0.2819, unit: kg*m^2, source: "derived: winter2009 thigh radius of gyration 0.323 l, I = m (0.323 x 0.429)^2"}
    length: {value: 0.429, unit: m, source: "derived: winter2009 thigh length 0.245 H, H = 1.75 m"}
    com: {value: [0.0, -0.1857], unit: m, source: "derived: winter2009 thigh COM 0.433 l below the hip"}
    points:
      swing_knee_point: {value: [0.0, -0.429], unit: m, source: "derived: winter2009 thigh length 0.245 H"}
  swing_shank:
    parent: swing_thigh
    joint:
      name: swing_knee
      at: swing_knee_point
      limits: {lower: -120, upper: 5, unit: deg, source: "assumed: exoskeleton knee range, flexion negative"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton knee actuator peak"}
    mass: {value: 8.92, unit: kg, source: "agrawal2017, knee link"}
    inertia: {value: 0.1511, unit: kg*m^2, source: "derived: winter2009 leg radius of gyration 0.302 l, I = m (0.302 x 0.431)^2"}
    length: {value: 0.431, unit: m, source: "derived: winter2009 leg length 0.246 H, H = 1.75 m"}
    com: {value: [0.0, -0.1866], unit: m, source: "derived: winter2009 leg COM 0.433 l below the knee"}
    points:
      swing_ankle_point: {value: [0.0, -0.431], unit: m, source: "derived: winter2009 leg length 0.246 H"}
  swing_foot:
    parent: swing_shank
    joint:
      name: swing_ankle
      at: swing_ankle_point
      limits: {lower: -30, upper: 30, unit: deg, source: "assumed: exoskeleton ankle range"}
      torque_limit: {value: 200.0, unit: N*m, source: "assumed: exoskeleton ankle actuator peak"}
    mass: {value: 2.92, unit: kg, source: "derived: agrawal2017 ankle sagittal 1.33 + ankle frontal 0.96 + toe 0.63 kg"}
    inertia: {value: 0.04661, unit: kg*m^2, source: "derived: winter2009 foot radius of gyration 0.475 l, I = m (0.475 x 0.266)^2"}
    length: {value: 0.266, unit: m, source: "derived: winter2009 foot length 0.152 H, H = 1.75 m"}
    com: {value: [0.103, -0.034], unit: m, source: "assumed: winter2009 foot COM at 0.50 of the ankle-to-toe segment"}
    points:
      swing_heel: {value: [-0.06, -0.068], unit: m, source: "derived: ankle height 0.039 H (winter2009); heel 0.06 m behind the ankle (assumed)"}
      swing_toe: {value: [0.206, -0.068], unit: m, source: "derived: foot length 0.266 m less the 0.06 m heel, ankle height 0.039 H (winter2009)"}
  torso:
    parent: pelvis
    joint:
      name: torso_pitch
      at: waist
      limits: {lower: -30, upper: 30, unit: deg, source: "assumed: human trunk pitch range while walking in the exoskeleton"}
    mass: {value: 40.29, unit: kg, source: "derived: agrawal2017 waist 26.94 + torso 13.35 kg"}
    inertia: {value: 0.58, unit: kg*m^2, source: "assumed: radius of gyration 0.30 x torso length 0.40 m"}
    length: {value: 0.404, unit: m, source: "derived: winter2009 shoulder height 0.818 H less hip height 0.530 H, less the 0.1 m pelvis"}
    com: {value: [0.0, 0.202], unit: m, source: "assumed: torso COM at half the waist-to-shoulder length"}
    points:
      shoulder: {value: [0.0, 0.404], unit: m, source: "derived: winter2009 shoulder height 0.818 H less hip height 0.530 H, less the 0.1 m pelvis"}
  stance_arm:
    parent: torso
    joint:
      name: stance_arm_pitch
      at: shoulder
      limits: {lower: -60, upper: 60, unit: deg, source: "assumed: arm swing range"}
    mass: {value: 3.5, unit: kg, source: "agrawal2017, arm"}
    inertia: {value: 0.2809, unit: kg*m^2, source: "derived: winter2009 total arm radius of gyration 0.368 l, I = m (0.368 x 0.77)^2"}
    length: {value: 0.77, unit: m, source: "derived: winter2009 upper arm + forearm + hand (0.186 + 0.146 + 0.108) H"}
    com: {value: [0.0, -0.408], unit: m, source: "derived: winter2009 total arm COM 0.530 l below the shoulder"}
    points:
      stance_hand: {value: [0.0, -0.77], unit: m, source: "derived: winter2009 arm length 0.44 H"}
  swing_arm:
    parent: torso
    joint:
      name: swing_arm_pitch
      at: shoulder
      limits: {lower: -60, upper: 60, unit: deg, source: "assumed: arm swing range"}
    mass: {value: 3.5, unit: kg, source: "agrawal2017, arm"}
    inertia: {value: 0.2809, unit: kg*m^2, source: "derived: winter2009 total arm radius of gyration 0.368 l, I = m (0.368 x 0.77)^2"}
    length: {value: 0.77, unit: m, source: "derived: winter2009 upper arm + forearm + hand (0.186 + 0.146 + 0.108) H"}
    com: {value: [0.0, -0.408], unit: m, source: "derived: winter2009 total arm COM 0.530 l below the shoulder"}
    points:
      swing_hand: {value: [0.0, -0.77], unit: m, source: "derived: winter2009 arm length 0.44 H"}
inputs:
  robot: [stance_hip, stance_knee, stance_ankle, swing_hip, swing_knee, swing_ankle]
  human: [torso_pitch, stance_arm_pitch, swing_arm_pitch]
contacts:
  flat_foot:
    kind: flat_foot
    constraints:
      - {point: stance_heel, axes: [x, y]}
      - {link_angle: stance_foot}
  swing_flat_foot:
    kind: flat_foot
    constraints:
      - {point: swing_heel, axes: [x, y]}
      - {link_angle: swing_foot}
domains:
  - name: single_support
    contact: flat_foot
    guard: {kind: point_height, point: swing_heel}
    reset: {impact: swing_flat_foot, relabel: true, reframe: stance_heel}
relabel:
  pairs:
    - [stance_thigh, swing_thigh]
    - [stance_shank, swing_shank]
    - [stance_foot, swing_foot]
    - [stance_arm, swing_arm]
