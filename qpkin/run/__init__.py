"""The run-time adapters around the controller, behind ``qpkin run``.

- :mod:`.sim`: the plants a command drives: ideal integration, or MuJoCo physics with joint
  servos;
- :mod:`.runner`: the closed loop (reference → set_target → step → plant), its log and metrics;
- :mod:`.report`: the files of a run (report.png, metrics.json, trajectory.csv).

They import the core and :mod:`qpkin.config`; the core imports none of them.
"""
