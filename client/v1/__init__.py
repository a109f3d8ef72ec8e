"""Generated protobuf and gRPC stubs for viewplan.v1 (scripts/gen_protos.sh)."""
