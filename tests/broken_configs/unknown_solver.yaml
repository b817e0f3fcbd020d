# fault: a solver that is not installed
robot:
  builtin: panda
controller:
  solver: gurobi
tasks:
  - name: tcp
    kind: frame
    frame: tcp
