# fault: a velocity limit for a joint the robot does not have
robot:
  builtin: panda
  velocity_limits:
    joint9: 1.0
tasks:
  - name: tcp
    kind: frame
    frame: tcp
