# fault: a rotation given twice (quaternion and rpy)
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    target:
      position: [0.3, 0.0, 0.5]
      quaternion: [0.0, 1.0, 0.0, 0.0]
      rpy: [3.14159, 0.0, 0.0]
