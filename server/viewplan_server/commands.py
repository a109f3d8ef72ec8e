"""``viewplan serve`` flags, registered with the ``viewplan`` CLI without importing gRPC or the library."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from dataclasses import fields

    from .config import ServerConfig

    p.add_argument("--address", default="127.0.0.1:50051", help="host:port (loopback by default)")
    for f in fields(ServerConfig):
        p.add_argument(f"--{f.name.replace('_', '-')}", dest=f.name, type=f.metadata["type"], default=f.default,
                       help=f"{f.metadata['help']} (default: {f.default})")
    p.add_argument("--token-file", default=None, metavar="PATH",
                   help="read the bearer token from the first line of this file (or set VIEWPLAN_TOKEN)")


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
    p.add_argument("--cameras", type=int, default=50_000, help="listed cameras of the watched job (0: sphere:20)")
    p.add_argument("--memory-faces", type=int, default=0, metavar="F",
                   help="also measure the server's peak memory while 4 clients create jobs on an F-face mesh")
    p.set_defaults(func=_bench)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="viewplan serve")
    add_arguments(p)
    return _run(p.parse_args(argv))
