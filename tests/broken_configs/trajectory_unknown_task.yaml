# fault: a trajectory that drives a task that does not exist
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
trajectory:
  task: tool
  kind: circle
  radius: 0.1
  period: 2.0
