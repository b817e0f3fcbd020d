"""The 3-D web view of qpkin runs and served sessions (an adapter: the core never imports it).

Built on rerun (``pip install 'qpkin[view]'``): a live page while ``qpkin run --view`` runs or
``qpkin view`` watches a served session, and ``.rrd`` recordings (``qpkin run --record``) that
the same viewer plays back on a timeline. See docs/view.md.

- :mod:`qpkin.view.frame`: :class:`ViewFrame`, the copy of one instant the view draws;
- :mod:`qpkin.view.scene`: the robot's geoms and kinematics from its MuJoCo model, limit colours;
- :mod:`qpkin.view.rerun_scene`: the rerun entities, plots and status panel;
- :mod:`qpkin.view.publisher`: the drawing process that keeps all of this off the tick path;
- :mod:`qpkin.view.session`: telemetry of a served session → frames;
- :mod:`qpkin.view.recording`: reading a ``.rrd`` recording back.

Only :mod:`frame` and :mod:`scene` import without rerun.
"""

from .frame import Segment, TaskFrame, ViewFrame

__all__ = ["Segment", "TaskFrame", "ViewFrame"]
