# fault: a model file that does not exist (paths are relative to this file)
robot:
  model: no_such_arm.xml
tasks:
  - name: tcp
    kind: frame
    frame: tcp
