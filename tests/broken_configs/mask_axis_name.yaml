# fault: a mask axis name that the task does not have
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: position
    frame: tcp
    mask: [x, yaw]
