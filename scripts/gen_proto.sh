#!/usr/bin/env bash
# Regenerate the Python stubs of qpkin/proto/qpkin/v1/controller.proto.
#
#   scripts/gen_proto.sh [OUT_DIR]
#
# OUT_DIR defaults to qpkin/proto (the committed stubs land in qpkin/proto/qpkin/v1/).
# tests/test_proto.py runs this into a temporary directory and compares the result with the
# committed files, so run it after every change of the .proto and commit the output.
#
# The .proto is compiled with `-I qpkin/proto`, so its canonical name stays
# "qpkin/v1/controller.proto" (what reflection and other languages see); the generated
# `from qpkin.v1 import ...` lines are then rewritten to the package path
# `qpkin.proto.qpkin.v1`.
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
  qpkin/proto/qpkin/v1/controller.proto
GRPC="$OUT/qpkin/v1/controller_pb2_grpc.py"
sed -i 's/^from qpkin\.v1 import controller_pb2/from qpkin.proto.qpkin.v1 import controller_pb2/' "$GRPC"
grep -q '^from qpkin.proto.qpkin.v1 import controller_pb2' "$GRPC"
