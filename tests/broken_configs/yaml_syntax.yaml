# fault: invalid YAML (a list item inside a mapping)
robot:
  builtin: panda
controller:
  dt: 0.002
  - solver: daqp
tasks: []
