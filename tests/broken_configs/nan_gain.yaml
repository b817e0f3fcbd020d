# fault: a NaN gain
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gain: .nan
