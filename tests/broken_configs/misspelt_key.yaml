# fault: a misspelt key (gian for gain)
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gian: 25.0
