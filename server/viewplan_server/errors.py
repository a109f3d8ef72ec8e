"""Domain errors -> gRPC status codes, in one place."""

from __future__ import annotations

import functools
import inspect

import grpc

from viewplan.errors import Cancelled, FlightError, InvalidInputError


class ServiceError(Exception):
    code = grpc.StatusCode.INTERNAL


class NotFound(ServiceError):
    code = grpc.StatusCode.NOT_FOUND


class ResourceExhausted(ServiceError):
    code = grpc.StatusCode.RESOURCE_EXHAUSTED


class FailedPrecondition(ServiceError):
    code = grpc.StatusCode.FAILED_PRECONDITION


class Unavailable(ServiceError):
    """The server is stopping: the client may retry once it is back."""

    code = grpc.StatusCode.UNAVAILABLE


class BadRequest(ServiceError):
    """Malformed requests that are not library input (upload framing, missing fields)."""

    code = grpc.StatusCode.INVALID_ARGUMENT


def status_of(exc: Exception) -> tuple[grpc.StatusCode, str]:
    if isinstance(exc, ServiceError):
        return exc.code, str(exc)
    if isinstance(exc, FlightError):  # valid input, but no safe flight in this scene
        return grpc.StatusCode.FAILED_PRECONDITION, str(exc)
    if isinstance(exc, InvalidInputError):
        return grpc.StatusCode.INVALID_ARGUMENT, str(exc)  # the message starts with the field name
    if isinstance(exc, Cancelled):
        return grpc.StatusCode.CANCELLED, str(exc) or "cancelled"
    import traceback

    traceback.print_exception(exc)  # the server log keeps the details; the client gets no internals
    return grpc.StatusCode.INTERNAL, "internal error (see the server log)"


def mapped(method):
    """Turn exceptions raised by a servicer method (unary or streaming) into status codes."""
    if inspect.isgeneratorfunction(method):
        @functools.wraps(method)
        def stream(self, request, context):
            try:
                yield from method(self, request, context)
            except Exception as exc:  # noqa: BLE001 -- every error becomes a status
                context.abort(*status_of(exc))
        return stream

    @functools.wraps(method)
    def unary(self, request, context):
        try:
            return method(self, request, context)
        except Exception as exc:  # noqa: BLE001
            context.abort(*status_of(exc))
    return unary
