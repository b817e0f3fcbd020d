"""The run-time adapters around the controller, behind ``qpkin run``.

- :mod:`.sim`: the plants a command drives: ideal integration, or MuJoCo physics with joint
  servos;
- :mod:`.runner`: the closed loop (reference → set_target → step → plant), its log and metrics;
- :mod:`.report`: the files of a run (report.png, metrics.json, trajectory.csv).
- :mod:`.startup`: what ``qpkin run`` skips before its first tick (the collector, MuJoCo's GL).

They import the core and :mod:`qpkin.config`; the core imports none of them.
"""
