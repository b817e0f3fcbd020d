# iiwa_nullspace.yaml: the tcp is held while the elbow moves (self-motion in the null space).
#
# A KUKA iiwa 14 has 7 joints for a 6-D tcp pose: one degree of freedom is left, the
# "elbow circle" of self-motion. Level 0 holds the tcp where it starts. Level 1 asks joint 3
# (the upper-arm rotation) to swing ±0.5 rad; it can only do so by moving every joint along
# the null space of the tcp Jacobian, so the elbow swings while the tcp stays put.
#
# Run it:  qpkin run configs/iiwa_nullspace.yaml      (8 s, two swings)
# Watch:   the tcp error stays at micrometres; the elbow task error is what the null space
#          (and the velocity and acceleration limits) cannot give it.

name: iiwa_nullspace
description: iiwa tcp held at level 0 while joint 3 swings at level 1 in the null space.

robot:
  builtin: iiwa14

controller:
  dt: 0.002
  solver: daqp

tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gain: 25.0         # 1/s
    priority: 0        # no target: the tcp holds its pose of the first tick
  - name: elbow
    kind: posture
    joints: [joint3]   # a one-axis posture task
    gain: 10.0         # 1/s
    priority: 1        # acts only in the null space of the tcp

limits:
  - kind: joint_position
    margin: 0.1        # rad
  - kind: joint_velocity   # the iiwa's own limits (1.31 to 2.36 rad/s)
  - kind: joint_acceleration
    a_max: 10.0        # rad/s²

trajectory:
  task: elbow
  kind: joint_sine     # θ_d(t) = θ0 + amplitude · sin(2π t / period), with its derivative
  joints: [joint3]
  amplitude: 0.5       # rad
  period: 4.0          # s
  feedforward: true

run:
  duration: 8.0
