"""viewplan on a Ray cluster (``pip install 'viewplan[ray]'``): an executor for sharded rendering
and batches. ``viewplan`` itself never imports Ray; the CLI finds this through the entry point
group ``viewplan.executors``.

Ray must send nothing off the machine: usage statistics are turned off before Ray is imported.
"""

from __future__ import annotations

import os
import socket

from viewplan.errors import InvalidInputError

#: Retries of a task whose worker process or node died (Ray re-runs it elsewhere).
MAX_RETRIES = 3


class RayExecutor:
    """Tasks on the Ray cluster at ``address`` (``host:port`` of the head's GCS, or ``auto``).

    ``map(fn, args_list)`` submits ``fn(*args)`` per item (one CPU each) and yields
    ``(index, result)`` as tasks finish; a task whose worker dies is retried up to
    :data:`MAX_RETRIES` times.
    """

    def __init__(self, address: str, connect_timeout: float = 5.0):
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if address != "auto":
            _check_reachable(address, connect_timeout)
        import ray

        if not ray.is_initialized():
            try:
                ray.init(address=address, log_to_driver=False, logging_level="ERROR",
                         configure_logging=False, include_dashboard=False)
            except Exception as exc:  # noqa: BLE001 -- Ray raises many types when it cannot connect
                raise InvalidInputError(f"cannot join the Ray cluster at {address}: {type(exc).__name__}",
                                        "ray") from None
        self._ray = ray

    def map(self, fn, args_list):
        ray = self._ray
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(fn)
        pending = {task.remote(*args): k for k, args in enumerate(args_list)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                yield pending.pop(ref), ray.get(ref)


def _check_reachable(address: str, timeout: float) -> None:
    """Fail fast, and clearly, when nothing listens at ``host:port``."""
    host, _, port = address.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            pass
    except (OSError, ValueError):
        raise InvalidInputError(f"no Ray cluster answers at {address} (give host:port of the head, or auto)",
                                "ray") from None
