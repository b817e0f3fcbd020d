# fault: an unknown joint in a posture task
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
  - name: elbow
    kind: posture
    joints: [joint3, joint8]
    priority: 1
