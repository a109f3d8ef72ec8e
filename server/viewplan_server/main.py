"""``viewplan serve``: the gRPC server with health checking, reflection, optional TLS and token."""

from __future__ import annotations

import hmac
import os
import signal
import sys
import threading
from concurrent import futures
from dataclasses import fields
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from . import convert, forks
from .config import ServerConfig
from .service import ViewPlanner
from .store import Store
from .worker import Manager

SERVICE = pb.DESCRIPTOR.services_by_name["ViewPlanner"].full_name
OPEN_METHODS = ("/grpc.health.v1.Health/", "/grpc.reflection.")


class TokenAuth(grpc.ServerInterceptor):
    """Require ``authorization: Bearer <token>``; health and reflection stay open (for probes)."""

    def __init__(self, token: str):
        self._expected = token.encode()

    def intercept_service(self, continuation, details):
        if details.method.startswith(OPEN_METHODS):
            return continuation(details)
        scheme, _, given = dict(details.invocation_metadata).get("authorization", "").strip().partition(" ")
        if scheme.lower() == "bearer" and hmac.compare_digest(given.strip().encode(), self._expected):
            return continuation(details)
        handler = continuation(details)

        def deny(request, context):
            context.abort(grpc.StatusCode.UNAUTHENTICATED, "missing or wrong bearer token")

        if handler is None:
            return None
        if handler.request_streaming and handler.response_streaming:
            return grpc.stream_stream_rpc_method_handler(deny)
        if handler.request_streaming:
            return grpc.stream_unary_rpc_method_handler(deny)
        if handler.response_streaming:
            return grpc.unary_stream_rpc_method_handler(deny)
        return grpc.unary_unary_rpc_method_handler(deny)


#: RPC threads kept for unary calls and health checks, beyond those streams may hold.
UNARY_THREADS = 32


def create_server(address: str = "127.0.0.1:0", config: ServerConfig | None = None):
    """Build the server (not started) and bind it: returns ``(server, port, parts)`` where ``parts``
    holds the ``store``, the job ``manager``, the ``servicer`` and the ``health`` servicer.
    ``127.0.0.1:0`` picks a free port, as tests do. Start with :func:`start`, stop with :func:`stop`.

    Streams cannot starve the rest: at most ``max_watchers`` WatchJob and ``max_uploads`` UploadMesh
    streams are open at once (more get RESOURCE_EXHAUSTED), and the thread pool holds
    :data:`UNARY_THREADS` more than they can take, for unary calls and health checks.

    ``config.ray`` (``host:port`` of a Ray head, or ``auto``) runs the jobs as tasks on that cluster
    (:mod:`viewplan_ray.jobs`); the ``ray`` extra must be installed."""
    config = config or ServerConfig()
    store = Store(config.data_dir)
    store.clear_uploads()
    for job_id, spec in store.without_replies():  # jobs of a data dir from before replies were stored
        store.set_replies(job_id, convert.replies(convert.StoredJob.from_dict(spec)))
    recovered = store.requeue_running()
    if config.ray:
        manager = _manager("ray")(store, config.ray, config.workers)
    else:
        manager = Manager(store, config.workers, config.max_job_seconds)
    interceptors = [TokenAuth(config.token)] if config.token else []
    threads = config.max_watchers + config.max_uploads + UNARY_THREADS
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=threads), interceptors=interceptors,
                         options=[("grpc.max_receive_message_length", 4 << 20),
                                  ("grpc.max_send_message_length", 4 << 20)])
    servicer = ViewPlanner(store, manager, config)
    pb_grpc.add_ViewPlannerServicer_to_server(servicer, server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable_server_reflection((SERVICE, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    if config.tls_cert:
        creds = grpc.ssl_server_credentials([(Path(config.tls_key).read_bytes(), Path(config.tls_cert).read_bytes())])
        port = server.add_secure_port(address, creds)
    else:
        port = server.add_insecure_port(address)
    return server, port, {"store": store, "manager": manager, "servicer": servicer, "health": health_servicer,
                          "recovered": recovered}


def _manager(name: str):
    """A job manager other than local processes, from the entry point group ``viewplan_server.managers``
    (``ray``: :class:`viewplan_ray.jobs.RayManager`, installed with the ``ray`` extra)."""
    from importlib.metadata import entry_points

    found = entry_points(group="viewplan_server.managers", name=name)
    if not found:
        raise ValueError(f"--{name}: needs the {name} extra (pip install 'viewplan[{name}]')")
    return next(iter(found)).load()


def start(server, parts) -> None:
    forks.start()  # from this thread, before any job or upload can need it
    parts["manager"].start()
    server.start()
    for name in ("", SERVICE):
        parts["health"].set(name, health_pb2.HealthCheckResponse.SERVING)


def stop(server, parts, grace: float = 10.0) -> None:
    """Report NOT_SERVING, drain in-flight RPCs, put running jobs back in the queue."""
    for name in ("", SERVICE):
        parts["health"].set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    parts["servicer"].changes.stop()  # open watch streams end now, not after the grace
    server.stop(grace=grace).wait()
    parts["servicer"].parsers.close()
    parts["manager"].stop()


def read_token(token: str | None, token_file: str | None) -> str | None:
    """The bearer token: ``--token``, else the first line of ``--token-file``, else ``$VIEWPLAN_TOKEN``."""
    if token_file:
        try:
            token = Path(token_file).read_text().strip().splitlines()[0].strip()
        except (OSError, IndexError, UnicodeDecodeError):
            raise ValueError("--token-file: cannot read a token from that file") from None
    token = token or os.environ.get("VIEWPLAN_TOKEN") or None
    if token is not None and not token.isprintable():
        raise ValueError("the token must be printable characters")
    return token


def serve(address: str = "127.0.0.1:50051", config: ServerConfig | None = None) -> int:
    from viewplan.errors import InvalidInputError

    config = config or ServerConfig()
    try:
        server, port, parts = create_server(address, config)
    except (ValueError, OSError, InvalidInputError) as exc:
        print(f"viewplan serve: {exc}", file=sys.stderr)
        return 2
    if port == 0:
        print(f"viewplan serve: cannot bind {address}", file=sys.stderr)
        return 1
    done = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):  # a second signal while stopping only sets it again
        signal.signal(sig, lambda signum, frame: done.set())
    start(server, parts)
    host = address.rsplit(":", 1)[0]
    recovered = parts["recovered"]
    where = f"{config.workers} Ray tasks on {config.ray}" if config.ray else f"{config.workers} workers"
    print(f"viewplan serve: listening on {host}:{port} (data {config.data_dir}, {where}"
          f"{', re-queued ' + str(len(recovered)) + ' interrupted jobs' if recovered else ''})", flush=True)
    while not done.wait(0.5):  # a signal taken by another thread only wakes a main thread that polls
        pass
    stop(server, parts)
    for sig in (signal.SIGTERM, signal.SIGINT):  # a late second signal must not kill the exiting interpreter,
        signal.signal(sig, signal.SIG_IGN)       # which puts back the default handlers as it ends
    print("viewplan serve: stopped", flush=True)
    return 0


def run(args) -> int:
    try:
        token = read_token(args.token, args.token_file)
        config = ServerConfig(**{f.name: getattr(args, f.name) for f in fields(ServerConfig)} | {"token": token})
    except ValueError as exc:
        print(f"viewplan serve: {exc}", file=sys.stderr)
        return 2
    return serve(args.address, config)
