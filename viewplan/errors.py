"""Typed exceptions shared by the library, the CLI and the server.

Every error that a user can cause is an :class:`InvalidInputError` naming the offending
``field``, so the CLI can print it and the server can map it to ``INVALID_ARGUMENT``.
"""

from __future__ import annotations


class ViewplanError(Exception):
    """Base class of all viewplan errors."""


class InvalidInputError(ViewplanError, ValueError):
    """Input that can never work: a broken mesh, an empty camera set, an RCC of 1.5, ..."""

    def __init__(self, message: str, field: str = ""):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


class MeshError(InvalidInputError):
    """The mesh cannot be loaded or fails validation."""

    def __init__(self, message: str, field: str = "mesh"):
        super().__init__(message, field)


class CameraError(InvalidInputError):
    """The camera set or a camera spec is invalid."""

    def __init__(self, message: str, field: str = "cameras"):
        super().__init__(message, field)


class ModelFileError(InvalidInputError):
    """A saved model file is unreadable or does not match the instance."""

    def __init__(self, message: str, field: str = "model"):
        super().__init__(message, field)


class FlightError(InvalidInputError):
    """A flight that cannot be flown safely: a leg no planner joins within the scene's limits, or a
    waypoint nearer the object or lower than they allow. The service fails such a job with
    FAILED_PRECONDITION; the CLI exits 2."""

    def __init__(self, message: str, field: str = "tour"):
        super().__init__(message, field)


class RenderError(ViewplanError):
    """The OpenGL back end could not be created or failed while rendering."""


class Cancelled(ViewplanError):
    """Work was stopped on request (a cancel callback returned True)."""
