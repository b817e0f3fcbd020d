# planar3r.yaml: a 2-D position task on a 3-joint planar arm.
#
# The arm moves in the x-y plane. The tcp position task controls x and y only
# (mask: [x, y]; z is neither controlled nor reachable), so one of the three joints is
# redundant: a posture task at level 1 uses it to stay near the start posture.
# The tcp follows a circle of radius 0.08 m in the plane with feedforward.
#
# Run it:  qpkin run configs/planar3r.yaml        (6 s)

name: planar3r
description: Planar 3R, 2-D tcp position on a circle, posture in the 1-D null space.

robot:
  builtin: planar3r
  q0: [0.3, 0.6, 0.6]  # rad (the model's home keyframe, written out)

controller:
  dt: 0.002
  solver: daqp

tasks:
  - name: tcp
    kind: position
    frame: tcp
    mask: [x, y]       # the controlled axes; equivalent to [true, true, false]
    gain: 25.0         # 1/s
    priority: 0
  - name: posture
    kind: posture
    gain: 2.0          # 1/s
    priority: 1

limits:
  - kind: joint_position
    margin: 0.05
  - kind: joint_velocity
    v_max: 2.0         # rad/s, every joint
  - kind: joint_acceleration
    a_max: [30.0, 30.0, 40.0]   # rad/s², one per joint

trajectory:
  task: tcp
  kind: circle
  radius: 0.08         # m
  period: 3.0          # s (0.17 m/s)
  axis: z              # the circle lies in the x-y plane
  feedforward: true

run:
  duration: 6.0
