"""Generated protobuf and gRPC stubs of proto/viewplan/v1 (scripts/gen_protos.sh), shared by server and client."""
