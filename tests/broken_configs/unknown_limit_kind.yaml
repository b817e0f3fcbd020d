# fault: an unknown limit kind
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
limits:
  - kind: joint_jerk
    j_max: 100.0
