"""The committed Python stubs match qpkin/proto/qpkin/v1/controller.proto.

Regenerates them with scripts/gen_proto.sh into a temporary directory and compares byte for
byte; when this fails, run ``scripts/gen_proto.sh`` and commit the result.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
V1 = ROOT / "qpkin" / "proto" / "qpkin" / "v1"
GENERATED = ("controller_pb2.py", "controller_pb2.pyi", "controller_pb2_grpc.py", "controller_pb2_grpc.pyi")


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
def test_committed_stubs_match_the_proto(tmp_path: Path) -> None:
    assert shutil.which("protoc-gen-mypy_grpc"), "typed stubs need mypy-protobuf (pip install)"
    subprocess.run(["bash", str(ROOT / "scripts" / "gen_proto.sh"), str(tmp_path)],
                   check=True, cwd=ROOT, timeout=120)
    for name in GENERATED:
        fresh = (tmp_path / "qpkin" / "v1" / name).read_bytes()
        committed = (V1 / name).read_bytes()
        assert fresh == committed, f"{name} is stale: run scripts/gen_proto.sh"


def test_generated_modules_import_from_the_package_path() -> None:
    from qpkin.proto.qpkin.v1 import controller_pb2, controller_pb2_grpc

    assert controller_pb2.DESCRIPTOR.package == "qpkin.v1"
    assert controller_pb2.DESCRIPTOR.name == "qpkin/v1/controller.proto"
    assert hasattr(controller_pb2_grpc, "ControllerServiceStub")
    text = (V1 / "controller_pb2_grpc.py").read_text()
    assert "from qpkin.proto.qpkin.v1 import controller_pb2" in text


def test_status_enum_matches_qpkin_status() -> None:
    from qpkin import Status
    from qpkin.proto.qpkin.v1 import controller_pb2 as pb
    from qpkin.service.convert import PB_TO_STATUS, STATUS_TO_PB

    assert set(STATUS_TO_PB) == set(Status)
    for status, value in STATUS_TO_PB.items():
        assert pb.Status.Name(value) == "STATUS_" + status.name
    assert set(PB_TO_STATUS) == set(pb.Status.values()) - {pb.STATUS_UNSPECIFIED}
