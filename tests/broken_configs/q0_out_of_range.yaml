# fault: an initial joint position outside the joint's range
robot:
  builtin: panda
  q0: {joint4: 0.5}
tasks:
  - name: tcp
    kind: frame
    frame: tcp
