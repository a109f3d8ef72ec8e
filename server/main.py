"""``viewplan serve``: the gRPC server with health checking, reflection, optional TLS and token."""

from __future__ import annotations

import hmac
import signal
import sys
import threading
from concurrent import futures
from pathlib import Path

import grpc
from grpc_health.v1 import health, health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection

from viewplan_client.v1 import viewplan_pb2 as pb
from viewplan_client.v1 import viewplan_pb2_grpc as pb_grpc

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


def create_server(address="127.0.0.1:0", data_dir="viewplan-data", workers=1, max_mesh_mb=256.0, tls_cert=None,
                  tls_key=None, token=None, max_queued=64, max_watchers=256, max_uploads=16,
                  max_job_seconds=3600.0, ray=None):
    """Build the server (not started) and bind it: returns ``(server, port, parts)`` where ``parts``
    holds the ``store``, the job ``manager`` and the ``health`` servicer. ``127.0.0.1:0`` picks a free
    port, as tests do. Start with :func:`start`, stop with :func:`stop`.

    Streams cannot starve the rest: at most ``max_watchers`` WatchJob and ``max_uploads`` UploadMesh
    streams are open at once (more get RESOURCE_EXHAUSTED), and the thread pool holds
    :data:`UNARY_THREADS` more than they can take, for unary calls and health checks.

    ``ray`` (``host:port`` of a Ray head, or ``auto``) runs the jobs as tasks on that cluster
    (:mod:`viewplan_server.ray_jobs`); the ``ray`` extra must be installed."""
    store = Store(data_dir)
    store.clear_uploads()
    recovered = store.recover()
    if ray:
        from .ray_jobs import RayManager

        manager = RayManager(store, ray, workers)
    else:
        manager = Manager(store, workers)
    interceptors = [TokenAuth(token)] if token else []
    threads = max_watchers + max_uploads + UNARY_THREADS
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=threads), interceptors=interceptors,
                         options=[("grpc.max_receive_message_length", 4 << 20),
                                  ("grpc.max_send_message_length", 4 << 20)])
    servicer = ViewPlanner(store, manager, max_mesh_mb, max_queued, max_watchers, max_uploads, max_job_seconds)
    pb_grpc.add_ViewPlannerServicer_to_server(servicer, server)
    health_servicer = health.HealthServicer()
    health_pb2_grpc.add_HealthServicer_to_server(health_servicer, server)
    reflection.enable_server_reflection((SERVICE, health.SERVICE_NAME, reflection.SERVICE_NAME), server)
    if tls_cert or tls_key:
        if not (tls_cert and tls_key):
            raise ValueError("--tls-cert and --tls-key go together")
        creds = grpc.ssl_server_credentials([(Path(tls_key).read_bytes(), Path(tls_cert).read_bytes())])
        port = server.add_secure_port(address, creds)
    else:
        port = server.add_insecure_port(address)
    return server, port, {"store": store, "manager": manager, "health": health_servicer, "recovered": recovered}


def start(server, parts) -> None:
    parts["manager"].start()
    server.start()
    for name in ("", SERVICE):
        parts["health"].set(name, health_pb2.HealthCheckResponse.SERVING)


def stop(server, parts, grace: float = 10.0) -> None:
    """Report NOT_SERVING, drain in-flight RPCs, put running jobs back in the queue."""
    for name in ("", SERVICE):
        parts["health"].set(name, health_pb2.HealthCheckResponse.NOT_SERVING)
    server.stop(grace=grace).wait()
    parts["manager"].stop()


def serve(address="127.0.0.1:50051", data_dir="viewplan-data", workers=1, max_mesh_mb=256.0, tls_cert=None,
          tls_key=None, token=None, max_queued=64, max_watchers=256, max_uploads=16, max_job_seconds=3600.0,
          ray=None) -> int:
    from viewplan.errors import InvalidInputError

    try:
        server, port, parts = create_server(address, data_dir, workers, max_mesh_mb, tls_cert, tls_key, token,
                                            max_queued, max_watchers, max_uploads, max_job_seconds, ray)
    except (ValueError, OSError, InvalidInputError) as exc:
        print(f"viewplan serve: {exc}", file=sys.stderr)
        return 2
    if port == 0:
        print(f"viewplan serve: cannot bind {address}", file=sys.stderr)
        return 1
    start(server, parts)
    host = address.rsplit(":", 1)[0]
    recovered = parts["recovered"]
    where = f"{workers} Ray tasks on {ray}" if ray else f"{workers} workers"
    print(f"viewplan serve: listening on {host}:{port} (data {data_dir}, {where}"
          f"{', re-queued ' + str(len(recovered)) + ' interrupted jobs' if recovered else ''})", flush=True)

    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda signum, frame: done.set())
    signal.signal(signal.SIGINT, lambda signum, frame: done.set())
    while not done.wait(0.5):  # a signal taken by another thread only wakes a main thread that polls
        pass
    stop(server, parts)
    print("viewplan serve: stopped", flush=True)
    return 0


def run(args) -> int:
    return serve(args.address, args.data_dir, args.workers, args.max_mesh_mb, args.tls_cert, args.tls_key,
                 args.token, args.max_queued, args.max_watchers, args.max_uploads, args.max_job_seconds, args.ray)
