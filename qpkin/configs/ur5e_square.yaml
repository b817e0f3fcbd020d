# ur5e_square.yaml: a non-redundant arm (square Jacobian) drawing a square.
#
# A UR5e has 6 joints for the 6-D tcp pose: J is square, there is no null space, and away
# from singularities the QP gives the chapter's θ̇ = J⁻¹(ẋ_d + K e) exactly (no posture task:
# it would have nothing left to act on). The tcp draws a 0.15 m square in the vertical y-z
# plane, one minimum-jerk segment per side, stopping at each corner, orientation held.
#
# Run it:  qpkin run configs/ur5e_square.yaml        (6 s: one square, then around again)

name: ur5e_square
description: UR5e tcp on a 0.15 m vertical square of min-jerk segments; square Jacobian.

robot:
  builtin: ur5e

controller:
  dt: 0.002
  solver: daqp
  damping: 1.0e-9      # a square Jacobian needs (almost) no regularisation

tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gain: 25.0         # 1/s
    priority: 0

limits:
  - kind: joint_position
    margin: 0.1        # rad
  - kind: joint_velocity   # 3.14 rad/s on every joint of the UR5e model
  - kind: joint_acceleration
    a_max: 20.0        # rad/s²

trajectory:
  task: tcp
  kind: min_jerk_sequence
  offsets:             # m, world, relative to the start: up, across, down, back
    - [0.0, 0.0, 0.15]
    - [0.0, 0.15, 0.15]
    - [0.0, 0.15, 0.0]
    - [0.0, 0.0, 0.0]
  segment_duration: 1.0   # s per side (peak speed 1.875 × 0.15 m / 1 s ≈ 0.28 m/s)
  dwell: 0.25             # s at each corner
  repeat: true

run:
  duration: 6.0
