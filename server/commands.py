"""``viewplan serve`` flags, registered with the ``viewplan`` CLI without importing gRPC or the library."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--address", default="127.0.0.1:50051", help="host:port (loopback by default)")
    p.add_argument("--data-dir", default="viewplan-data")
    p.add_argument("--workers", type=int, default=1, help="jobs run at once, one process (or Ray task) each")
    p.add_argument("--max-mesh-mb", type=float, default=256.0)
    p.add_argument("--max-queued", type=int, default=64)
    p.add_argument("--tls-cert", default=None)
    p.add_argument("--tls-key", default=None)
    p.add_argument("--token", default=None, help="require 'authorization: Bearer TOKEN'")
    p.add_argument("--max-watchers", type=int, default=256, help="WatchJob streams open at once")
    p.add_argument("--max-uploads", type=int, default=16, help="UploadMesh streams open at once")
    p.add_argument("--max-job-seconds", type=float, default=3600.0,
                   help="largest time_limit a job may ask for (seconds)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run jobs as tasks on the Ray cluster at host:port (or auto); needs the ray extra")


def _run(args) -> int:
    from .main import run

    return run(args)


def _bench(args) -> int:
    from .bench import run

    return run(args)


def register(subparsers) -> None:
    """Hook for the ``viewplan`` CLI (entry point group ``viewplan.commands``)."""
    p = subparsers.add_parser("serve", help="run the gRPC service")
    add_arguments(p)
    p.set_defaults(func=_run)
    p = subparsers.add_parser("bench-service", help="health latency under open WatchJob streams and planning clients")
    p.add_argument("--streams", type=int, default=200, help="WatchJob streams held open")
    p.add_argument("--clients", type=int, default=32, help="clients that each plan and wait")
    p.add_argument("--workers", type=int, default=2, help="job worker processes")
    p.set_defaults(func=_bench)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="viewplan serve")
    add_arguments(p)
    return _run(p.parse_args(argv))
