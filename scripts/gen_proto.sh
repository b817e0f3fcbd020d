#!/usr/bin/env bash
# Regenerate the Python stubs of qpkin/proto/qpkin/v1/controller.proto.
#
#   scripts/gen_proto.sh [OUT_DIR]
#
# OUT_DIR defaults to qpkin/proto (the committed stubs land in qpkin/proto/qpkin/v1/).
# tests/test_proto.py runs this into a temporary directory and compares the result with the
# committed files, so run it after every change of the .proto and commit the output.
#
# Outputs: controller_pb2.py (messages), controller_pb2.pyi (--pyi_out), controller_pb2_grpc.py
# (service) and controller_pb2_grpc.pyi (typed service stubs, mypy-protobuf's
# protoc-gen-mypy_grpc, so `mypy --strict` can check the code that calls them).
#
# The .proto is compiled with `-I qpkin/proto`, so its canonical name stays
# "qpkin/v1/controller.proto" (what reflection and other languages see); the generated
# `from qpkin.v1 import ...` lines are then rewritten to the package path
# `qpkin.proto.qpkin.v1`. protoc's .pyi uses bare generics that `mypy --strict` rejects, so
# the .pyi files get a `# mypy: ignore-errors` first line (generated code is not ours to
# lint; mypy still reads their types).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="${1:-$ROOT/qpkin/proto}"
mkdir -p "$OUT"
cd "$ROOT"
python -m grpc_tools.protoc \
  -I qpkin/proto \
  --python_out="$OUT" \
  --pyi_out="$OUT" \
  --grpc_python_out="$OUT" \
  --mypy_grpc_out="$OUT" \
  qpkin/proto/qpkin/v1/controller.proto
GEN="$OUT/qpkin/v1"
for f in "$GEN/controller_pb2_grpc.py" "$GEN/controller_pb2_grpc.pyi"; do
  sed -i 's/^from qpkin\.v1 import controller_pb2/from qpkin.proto.qpkin.v1 import controller_pb2/' "$f"
  grep -q '^from qpkin.proto.qpkin.v1 import controller_pb2' "$f"
done
sed -i '1i # mypy: ignore-errors' "$GEN/controller_pb2.pyi" "$GEN/controller_pb2_grpc.pyi"
