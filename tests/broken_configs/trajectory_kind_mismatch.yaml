# fault: a joint trajectory on a Cartesian task
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
trajectory:
  task: tcp
  kind: joint_sine
  joints: [joint3]
  amplitude: 0.5
  period: 4.0
