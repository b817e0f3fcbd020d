# panda_dodge.yaml: a ball passes the Panda's elbow while the tool holds its pose.
#
# A sphere of radius 5 cm flies along −y at 0.3 m/s, 0.78 m above the floor, right where
# the Panda's elbow is at the home posture. The tcp task (priority 0) holds the start pose; the
# posture task (priority 1) would keep the elbow where it is. The collision limit keeps every
# robot collision capsule at least d_safe = 2 cm from the ball (and the links off each other):
# it can only be satisfied by moving the elbow, which the 7-joint arm does in the null space
# of the tcp task, so the tool stays put. The ball's velocity enters the limit's rows (ḋ
# includes the obstacle's motion), so the elbow starts moving before the ball arrives.
#
# Run it:        qpkin run panda_dodge     (report.png plots the smallest distance vs d_safe)
#                qpkin run panda_dodge --view
# Units: SI (m, rad, s); gains in 1/s.

name: panda_dodge
description: Panda elbow dodges a ball passing at 0.3 m/s while the tcp holds its pose.

robot:
  builtin: panda

controller:
  dt: 0.002                # s
  solver: daqp
  damping: 1.0e-6

tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gain: 25.0             # 1/s
    priority: 0
  - name: posture
    kind: posture
    gain: 1.0              # 1/s: a preference, in the null space of the tcp task
    priority: 1

limits:
  - kind: joint_position
    margin: 0.05
  - kind: joint_velocity
  - kind: joint_acceleration
    a_max: 20.0            # rad/s²
  - kind: collision
    obstacles: [ball]      # and the default self-collision pairs
    d_safe: 0.02           # m: never closer than this after a tick
    d_influence: 0.10      # m: pairs closer than this get a row and are reported
    gain: 0.02             # the gap may close by at most 2 % per tick (10/s at 2 ms)

obstacles:
  - name: ball
    shape: sphere
    size: [0.05]           # radius, m
    position: [-0.20, 0.60, 0.78]   # m, world: beside the elbow
    motion:
      kind: twist          # constant world-aligned twist over a time window
      twist: [0.0, -0.3, 0.0, 0.0, 0.0, 0.0]   # m/s, rad/s
      t0: 0.5              # s: starts moving at 0.5 s ...
      duration: 4.0        # ... for 4 s (1.2 m), then rests
    # max_age_s: 0.1       # `qpkin serve`: an update older than this stops the robot

# The tcp holds the pose it starts at (for `qpkin run`; the service's targets come from a commander).
trajectory:
  task: tcp
  kind: hold

plant:
  kind: ideal

run:
  duration: 6.0            # s
