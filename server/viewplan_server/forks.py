"""The fork server that every job and mesh-parser process of this server is forked from.

It is started once, with the planning pipeline, trimesh and pyrender imported, so a job or a parse
starts in milliseconds instead of importing for a second or more. None of the preloaded modules makes
a GL context or starts a thread, which is what makes forking from it safe. It is started with the
signals that a terminal or a service manager sends to the whole process group blocked; it and every
process forked from it keep them blocked, and the server stops those processes itself. A forked
process ends with the server (:func:`end_with`): its parent is the fork server, which lives on as long
as any process forked from it does.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import select
import signal
import threading
from multiprocessing import forkserver, resource_tracker

GROUP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}
PRELOAD = ["viewplan_server.worker", "viewplan_server.ingest", "viewplan.pipeline", "viewplan.methods",
           "viewplan.render", "pyrender", "trimesh"]


def context() -> mp.context.ForkServerContext:
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def start() -> None:
    """Start the fork server now (idempotent), with :data:`GROUP_SIGNALS` blocked in it."""
    context()
    # launching multiprocessing's resource tracker unblocks SIGINT and SIGTERM in the launching
    # thread, so it is launched first, and the fork server after it with the signals blocked
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, GROUP_SIGNALS)
    try:
        forkserver.ensure_running()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def end_with(pid: int) -> None:
    """End this process when process ``pid`` (the server) ends, or now if it has, so a kill -9 of the
    server leaves no orphan writing results. Call it first in a forked process's entry point."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        os._exit(1)

    def watch():
        select.select([fd], [], [])  # a pidfd turns readable when its process ends
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=watch, daemon=True, name="end-with-server").start()
