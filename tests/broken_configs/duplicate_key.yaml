# fault: a key given twice in one mapping
robot:
  builtin: panda
controller:
  dt: 0.002
  dt: 0.001
tasks:
  - name: tcp
    kind: frame
    frame: tcp
