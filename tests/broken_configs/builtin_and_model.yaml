# fault: both a builtin robot and a model file
robot:
  builtin: panda
  model: my_arm.xml
tasks:
  - name: tcp
    kind: frame
    frame: tcp
