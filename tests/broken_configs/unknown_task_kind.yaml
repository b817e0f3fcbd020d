# fault: an unknown task kind
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: pose
    frame: tcp
