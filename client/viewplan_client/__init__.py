"""Python client for the viewplan gRPC service; needs only grpcio, protobuf and numpy."""

from .api import (
    Client,
    ClientError,
    FailedPrecondition,
    InvalidArgument,
    NotFound,
    ResourceExhausted,
    Unauthenticated,
)

__all__ = ["Client", "ClientError", "InvalidArgument", "NotFound", "ResourceExhausted", "Unauthenticated",
           "FailedPrecondition"]
