# fault: a mask with the wrong number of axes
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    mask: [true, true, true]
