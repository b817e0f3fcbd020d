"""Protocol buffers ↔ numpy: quaternions, targets of every kind, replies, metrics labels."""

from __future__ import annotations

import numpy as np
import pytest

import qpkin
from qpkin import Status, limits, tasks
from qpkin.proto.qpkin.v1 import controller_pb2 as pb
from qpkin.se3 import so3_exp
from qpkin.service import convert
from qpkin.service.metrics import Metrics
from qpkin.service.session import TickResult


@pytest.fixture
def ctrl() -> qpkin.Controller:
    robot = qpkin.Robot.builtin("panda")
    return qpkin.Controller(
        robot,
        tasks=[
            tasks.FrameTask("tcp", frame="tcp", gain=10.0),
            tasks.PositionTask("point", frame="tcp", priority=1),
            tasks.OrientationTask("orient", frame="tcp", priority=1),
            tasks.PostureTask("posture", priority=2, joints=["joint1", "joint2"]),
            tasks.DampingTask("damp", priority=2),
        ],
        limits=[limits.JointVelocityLimit()],
    )


def random_rotations(n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out.append(so3_exp(axis * rng.uniform(0, np.pi)))
    out.append(so3_exp(np.array([0.0, 0.0, np.pi - 1e-9])))
    return out


def test_quaternion_round_trip() -> None:
    for R in random_rotations(200):
        qv = convert.matrix_to_quat(R)
        assert qv[0] >= 0 and abs(np.linalg.norm(qv) - 1) < 1e-15
        np.testing.assert_allclose(convert.quat_to_matrix(qv), R, atol=1e-14)


@pytest.mark.parametrize(
    ("task", "kind", "target"),
    [
        ("tcp", "frame", {"twist": np.arange(6.0), "twist_frame": "body"}),
        ("point", "position", {"position": [0.1, 0.2, 0.3], "velocity": [0.0, 0.1, 0.0]}),
        ("orient", "orientation", {"rotation": so3_exp(np.array([0.1, 0.2, 0.3])),
                                   "angular_velocity": [0.0, 0.0, 0.5]}),
        ("posture", "posture", {"q": [0.1, 0.2], "qdot": [0.0, 0.3]}),
    ],
)
def test_targets_round_trip(ctrl: qpkin.Controller, task: str, kind: str, target: dict[str, object]) -> None:
    msg = convert.target_to_proto(task, kind, target)
    assert msg.WhichOneof("target") == kind
    u = convert.parse_target(pb.TaskTarget.FromString(msg.SerializeToString()), ctrl, "t")
    assert u.task == task and set(u.kwargs) == set(target)
    for k, v in target.items():
        if isinstance(v, str):
            assert u.kwargs[k] == v
        else:
            np.testing.assert_allclose(u.kwargs[k], v, atol=1e-14)
    ctrl.set_target(u.task, **u.kwargs)  # the controller accepts it as is


def test_pose_round_trip(ctrl: qpkin.Controller) -> None:
    T = ctrl.robot.fk(ctrl.robot.q_home, "tcp")
    u = convert.parse_target(convert.target_to_proto("tcp", "frame", {"pose": T}), ctrl, "t")
    np.testing.assert_allclose(u.kwargs["pose"], T, atol=1e-14)


def test_tasks_without_targets_are_refused(ctrl: qpkin.Controller) -> None:
    with pytest.raises(qpkin.InvalidInput) as exc:
        convert.parse_target(pb.TaskTarget(task="damp", posture=pb.PostureTarget()), ctrl, "t")
    assert exc.value.field == "t.task" and "takes no target" in str(exc.value)


def test_a_target_of_the_wrong_kind_is_refused(ctrl: qpkin.Controller) -> None:
    with pytest.raises(qpkin.InvalidInput) as exc:
        convert.parse_target(pb.TaskTarget(task="point", frame=pb.FrameTarget()), ctrl, "targets[3]")
    assert exc.value.field == "targets[3].frame" and "PositionTask" in str(exc.value)


def test_client_side_packing_rejects_unknown_keys() -> None:
    with pytest.raises(qpkin.InvalidInput) as exc:
        convert.target_to_proto("tcp", "frame", {"position": [0, 0, 0]})
    assert exc.value.field == "tcp.position"


def test_control_reply_carries_everything() -> None:
    r = TickResult(seq=9, tick=3, qdot=np.ones(2), q_next=np.zeros(2), status=Status.CONSTRAINED,
                   message="m", errors={"a": np.arange(3.0)}, solve_time_s=1e-4,
                   active_limits=("joint_velocity:j1:upper",))
    out = pb.ControlReply.FromString(convert.control_reply(r).SerializeToString())
    assert out.seq == 9 and out.tick == 3 and out.status == pb.STATUS_CONSTRAINED
    assert list(out.qdot) == [1.0, 1.0] and list(out.q_next) == [0.0, 0.0]
    assert out.errors[0].task == "a" and list(out.errors[0].error) == [0.0, 1.0, 2.0]
    assert out.solve_time_us == pytest.approx(100.0)
    assert list(out.active_limits) == ["joint_velocity:j1:upper"]


def test_rejected_input_metric_uses_the_root_field() -> None:
    m = Metrics()
    for f in ("q[3]", "targets[0].frame.pose.orientation", "targets", "timestamp_s", ""):
        m.rejected_input(f)
    got = {s.labels["field"]: s.value for s in m.rejected.collect()[0].samples if s.name.endswith("_total")}
    assert got == {"q": 1, "targets": 2, "timestamp_s": 1, "other": 1}
