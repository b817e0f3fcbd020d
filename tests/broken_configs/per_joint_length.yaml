# fault: a per-joint list of the wrong length
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
limits:
  - kind: joint_velocity
  - kind: joint_acceleration
    a_max: [10.0, 10.0]
