# fault: a physics timestep coarser than the control period
robot:
  builtin: panda
controller:
  dt: 0.002
tasks:
  - name: tcp
    kind: frame
    frame: tcp
plant:
  kind: mujoco
  timestep: 0.01
