# fault: the task list is missing
robot:
  builtin: panda
controller:
  dt: 0.002
