# fault: a task name used twice
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
  - name: tcp
    kind: posture
