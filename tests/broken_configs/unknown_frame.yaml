# fault: an unknown frame
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: gripper
