# fault: three problems at once; each gets its own message
robot:
  builtin: panda
controller:
  dt: 0
  integrate_from: predicted
tasks:
  - name: tcp
    kind: frame
    frame: tcp
    priority: -1
