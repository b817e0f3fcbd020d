# fault: a wrong type (a word where a gain in 1/s is expected)
robot:
  builtin: panda
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    gain: fast
