# panda_circle.yaml: the default of `qpkin run`.
#
# A Franka Panda (7 joints) moves its tool centre point around a circle of radius 0.1 m at
# about 0.3 m/s. The controller sees a *moving target*: every tick the trajectory sends the
# desired pose and its twist (the analytic derivative) as feedforward, so the tcp error obeys
# ė + K e ≈ 0 and stays far below a millimetre. The seventh joint is redundant: a posture task
# at a lower priority uses it (the null space of the tcp task) to stay near the home posture.
# Joint position, velocity and acceleration limits keep every command feasible.
#
# Run it:        qpkin run                       (this file is the default)
#                qpkin run --plant mujoco        (physics with joint servos instead)
# Check it:      qpkin validate qpkin/configs/panda_circle.yaml
# All keys:      docs/yaml.md, or `qpkin schema` for the JSON Schema.
# Units: SI everywhere (m, rad, s); gains in 1/s.

name: panda_circle
description: Panda tcp on a 0.1 m circle at 0.3 m/s with feedforward, posture in the null space.

robot:
  builtin: panda           # one of `qpkin robots`; or `model: path/to/arm.xml` (relative to this file)
  # q0 defaults to the model's "home" keyframe; give a list (rad) or a mapping joint: rad.

controller:
  dt: 0.002                # control period, s (500 Hz)
  solver: daqp             # any of `qpkin solvers`
  damping: 1.0e-6          # tiny Tikhonov term: keeps the redundant levels well posed
  integrate_from: measured # q_next = measured q + qdot * dt (closed loop)

tasks:
  # Priority 0: the full tcp pose (position and orientation). gain is K in 1/s: without
  # feedforward the error would decay with time constant 1/K = 40 ms; with it, the error
  # is what remains after the derivative of the reference has been sent.
  - name: tcp
    kind: frame
    frame: tcp
    gain: 25.0             # 1/s
    priority: 0
    error: body            # e = log(T⁻¹ T_d) in the tcp frame (the chapter's e_b)
  # Priority 1: keep the home posture, but only with what the tcp task leaves free.
  - name: posture
    kind: posture
    gain: 1.0              # 1/s: slow, it is a preference
    priority: 1

limits:
  - kind: joint_position   # stay inside the model's ranges ...
    margin: 0.05           # ... and start braking 0.05 rad before them
    gain: 0.5              # velocity damper gamma in (0, 1]
  - kind: joint_velocity   # |qdot| <= the Panda's own limits (2.175 / 2.61 rad/s)
  - kind: joint_acceleration
    a_max: 20.0            # rad/s², every joint

# The reference for `qpkin run`: which task it drives and how.
trajectory:
  task: tcp
  kind: circle
  radius: 0.1              # m
  period: 2.1              # s, so the speed is 2π·0.1/2.1 = 0.30 m/s
  axis: z                  # circle in the horizontal plane
  # no center: the circle passes through the tcp at t = 0 (no jump at the start)
  feedforward: true        # send the analytic twist; try false to see the gain alone

plant:
  kind: ideal              # q integrates qdot exactly; `mujoco` simulates dynamics and servos

run:
  duration: 10.0           # s
