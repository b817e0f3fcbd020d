# fault: a builtin robot that does not exist
robot:
  builtin: pandas
tasks:
  - name: tcp
    kind: frame
    frame: tcp
