"""viewplan on a Ray cluster (``pip install 'viewplan[ray]'``): an executor for sharded rendering
and batches, and a loopback cluster for tests and benchmarks. ``viewplan`` itself never imports Ray;
the CLI finds this through the entry point group ``viewplan.executors``.

Ray must send nothing off the machine: usage statistics are turned off before Ray is imported.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

from viewplan.errors import InvalidInputError

#: Retries of a task whose worker process or node died (Ray re-runs it elsewhere).
MAX_RETRIES = 3


class RayExecutor:
    """Tasks on the Ray cluster at ``address``: ``host:port`` of the head's GCS, ``auto`` (the
    cluster this machine belongs to), or ``local`` (a loopback cluster started here, stopped at exit).

    ``map(fn, args_list)`` submits ``fn(*args)`` per item (one CPU each) and yields
    ``(index, result)`` as tasks finish; a task whose worker dies is retried up to
    :data:`MAX_RETRIES` times.
    """

    def __init__(self, address: str, connect_timeout: float = 5.0):
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if importlib.util.find_spec("ray") is None:  # checked without importing: Ray reads its variables once
            raise InvalidInputError("needs the ray extra: pip install 'viewplan[ray]'", "ray")
        if address == "local":  # a loopback cluster of this machine's cores, for this process's lifetime
            stack = contextlib.ExitStack()
            address = stack.enter_context(local_cluster(nodes=1, cpus_per_node=os.cpu_count() or 1))
            atexit.register(stack.close)
        if address != "auto":
            _check_reachable(address, connect_timeout)
            if _is_loopback(address.rpartition(":")[0]):
                os.environ.update(LOOPBACK_ENV)  # this driver's servers stay on loopback too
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
        """Run ``fn(*args)`` for each of ``args_list`` as tasks; yields ``(index, result)`` as they end.
        An argument object shared by several tasks (a mesh, the cameras) goes into the object store
        once, so each node fetches it once rather than with every task."""
        ray = self._ray
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(fn)
        stored: dict[int, object] = {}

        def shared(arg):
            if isinstance(arg, int | float | str | bool | None):
                return arg
            if id(arg) not in stored:
                stored[id(arg)] = ray.put(arg)
            return stored[id(arg)]

        pending = {task.remote(*map(shared, args)): k for k, args in enumerate(args_list)}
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


#: A driver of a cluster on 127.0.0.1 stays there: without the first variable Ray replaces the
#: loopback address by the machine's own (``ray._private.services.resolve_ip_for_localhost``), and
#: the driver's servers listen on it. Usage statistics stay off; the loopback cluster needs no token.
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0",
                "RAY_AUTH_MODE": "disabled"}

#: ``ray start`` that keeps ``--node-ip-address 127.0.0.1`` (so every server of the node binds
#: loopback only) and still lets worker nodes join, which the variable above would forbid.
_RAY_START_LOOPBACK = ("import sys; from ray._private import services; "
                       "services.resolve_ip_for_localhost = lambda host: host; "
                       "from ray.scripts.scripts import main; sys.argv[0] = 'ray'; sys.exit(main())")


def _is_loopback(host: str) -> bool:
    return host in ("localhost", "::1", "[::1]") or host.startswith("127.")


@contextlib.contextmanager
def local_cluster(nodes: int = 2, cpus_per_node: int = 1, timeout: float = 60.0):
    """A Ray cluster on 127.0.0.1 only: a head and ``nodes - 1`` worker nodes, each a ``ray start
    --block`` process with ``cpus_per_node`` CPUs. Yields the head's ``127.0.0.1:PORT``; on exit
    each ``ray start`` is stopped by its process id (SIGTERM stops the Ray processes it started)
    and the temporary directory is removed. Nothing here runs a broad ``ray stop``."""
    ray_start = [sys.executable, "-c", _RAY_START_LOOPBACK, "start"]
    port = _free_port()
    address = f"127.0.0.1:{port}"
    temp = tempfile.mkdtemp(prefix="vpray-")  # short: Ray's socket paths must fit in 107 bytes
    env = {**os.environ, **LOOPBACK_ENV}
    env.pop("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")
    common = ["--block", "--node-ip-address", "127.0.0.1", "--num-cpus", str(cpus_per_node),
              "--disable-usage-stats"]
    head = [*ray_start, "--head", "--port", str(port), "--include-dashboard", "false",
            "--temp-dir", temp, *common]
    procs = []
    try:
        procs.append(subprocess.Popen(head, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))
        _wait_listening(port, timeout, procs[0])
        for _ in range(nodes - 1):
            procs.append(subprocess.Popen([*ray_start, "--address", address, *common], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                          start_new_session=True))
        _wait_nodes(address, nodes, timeout, env)
        yield address
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)  # its own session: this reaches only what it started
                proc.wait()
        shutil.rmtree(temp, ignore_errors=True)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, timeout: float, proc: subprocess.Popen) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"ray start --head exited with code {proc.returncode}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=1):
            return
        time.sleep(0.2)
    raise TimeoutError(f"the Ray head did not listen on 127.0.0.1:{port} within {timeout:g} s")


def _wait_nodes(address: str, nodes: int, timeout: float, env: dict) -> None:
    """Until ``ray status`` lists ``nodes`` alive nodes (in a child, so this process need not join)."""
    probe = ("import ray, sys, time\n"
             f"ray.init(address={address!r}, log_to_driver=False, logging_level='ERROR')\n"
             f"end = time.monotonic() + {timeout}\n"
             f"while sum(n['Alive'] for n in ray.nodes()) < {nodes}:\n"
             "    if time.monotonic() > end: sys.exit(1)\n"
             "    time.sleep(0.2)\n")
    r = subprocess.run([sys.executable, "-c", probe], env={**env, **LOOPBACK_ENV}, capture_output=True,
                       timeout=timeout + 30)
    if r.returncode != 0:
        raise TimeoutError(f"fewer than {nodes} Ray nodes joined within {timeout:g} s")
