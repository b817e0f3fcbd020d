# panda_pose.yaml: point to point with strict priorities.
#
# Three priority levels on a Panda (7 joints):
#   level 0  tcp_position     the tcp moves 0.35 m along a minimum-jerk path (3 axes)
#   level 1  tcp_orientation  the tcp turns 0.4 rad about the vertical, but only with what
#                             level 0 leaves free (3 axes)
#   level 2  elbow_height     keep the elbow at its height (1 axis, mask [z]): the last
#                             redundant degree of freedom (7 − 3 − 3 = 1)
# Strict means a lower level never changes what a higher level achieves: the position
# tracking is the same with or without levels 1 and 2 (try deleting them).
#
# Run it:  qpkin run configs/panda_pose.yaml        (3 s)
# Units: m, rad, s; gains in 1/s.

name: panda_pose
description: Minimum-jerk point to point at level 0, orientation at level 1, elbow height at level 2.

robot:
  builtin: panda

controller:
  dt: 0.002          # s
  solver: daqp
  damping: 1.0e-6

tasks:
  - name: tcp_position
    kind: position
    frame: tcp
    gain: 20.0       # 1/s
    priority: 0
  - name: tcp_orientation
    kind: orientation
    frame: tcp
    gain: 5.0        # 1/s: the 0.4 rad turn decays with time constant 0.2 s
    priority: 1
    target:
      # the start orientation is roll = π (tool pointing down); add 0.4 rad of yaw
      rpy: [3.14159265, 0.0, 0.4]      # rad, R = Rz(yaw) Ry(pitch) Rx(roll)
  - name: elbow_height
    kind: position
    frame: elbow
    mask: [z]        # only the height; x and y are free
    gain: 2.0        # 1/s
    priority: 2

limits:
  - kind: joint_position
    margin: 0.1      # rad
  - kind: joint_velocity
  - kind: joint_acceleration
    a_max: 15.0      # rad/s²
  - kind: frame_speed
    frame: tcp
    v_max: 0.5       # m/s per axis: the min-jerk peak (1.875 × 0.35 m / 2 s ≈ 0.33 m/s) stays below

trajectory:
  task: tcp_position
  kind: min_jerk
  duration: 2.0                 # s, motion time
  offset: [0.10, 0.30, -0.15]   # m, world: forward, left, down (0.35 m in all)
  feedforward: true

run:
  duration: 3.0     # s: 2 s of motion, then 1 s at rest
