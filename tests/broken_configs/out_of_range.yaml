# fault: an out-of-range value (negative control period)
robot:
  builtin: panda
controller:
  dt: -0.002
tasks:
  - name: tcp
    kind: frame
    frame: tcp
