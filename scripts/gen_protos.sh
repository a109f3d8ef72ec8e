#!/usr/bin/env bash
# Regenerate the committed gRPC stubs in proto/viewplan_proto/v1 from proto/viewplan/v1/viewplan.proto.
# Usage: scripts/gen_protos.sh [OUT_DIR]   (default: proto/viewplan_proto/v1; CI generates elsewhere and diffs)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-proto/viewplan_proto/v1}
py=${PYTHON:-.venv/bin/python}
tmp=$(mktemp -d)
"$py" -m grpc_tools.protoc -I proto --python_out="$tmp" --pyi_out="$tmp" --grpc_python_out="$tmp" \
    proto/viewplan/v1/viewplan.proto
mkdir -p "$out"
# the stubs live in viewplan_proto.v1: the proto path viewplan/v1 would shadow the library package
sed 's/^from viewplan\.v1 import/from viewplan_proto.v1 import/' "$tmp/viewplan/v1/viewplan_pb2_grpc.py" \
    > "$out/viewplan_pb2_grpc.py"
cp "$tmp/viewplan/v1/viewplan_pb2.py" "$tmp/viewplan/v1/viewplan_pb2.pyi" "$out/"
[ -f "$out/__init__.py" ] || echo '"""Generated protobuf and gRPC stubs for viewplan.v1 (scripts/gen_protos.sh)."""' > "$out/__init__.py"
rm -rf "$tmp"
