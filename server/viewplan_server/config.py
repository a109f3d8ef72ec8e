"""``ServerConfig``: every option and limit of one server, each defaulted and documented once.

``viewplan serve`` makes one flag per field (``--max-store-mb`` for ``max_store_mb``) from this table.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields


def _opt(default, help: str, kind=None):
    return field(default=default, metadata={"help": help, "type": kind or type(default)})


@dataclass(frozen=True)
class ServerConfig:
    data_dir: str = _opt("viewplan-data", "folder of the SQLite store, meshes and results")
    workers: int = _opt(1, "jobs run at once, one process (or Ray task) each")
    max_mesh_mb: float = _opt(256.0, "largest mesh file an upload may carry (MiB)")
    max_store_mb: float = _opt(4096.0, "most the stored meshes (files and parsed arrays) may hold (MiB); "
                               "uploads past it get RESOURCE_EXHAUSTED")
    max_queued: int = _opt(64, "queued jobs at most; more get RESOURCE_EXHAUSTED")
    max_watchers: int = _opt(256, "WatchJob streams open at once")
    max_uploads: int = _opt(16, "UploadMesh streams open at once")
    max_job_seconds: float = _opt(3600.0, "largest time_limit a job may ask for, and the wall time after which a "
                                  "running job (rendering included) is stopped and fails (seconds)")
    max_job_pixels: float = _opt(4e9, "largest cameras x width x height a job may render (pixels)")
    tls_cert: str | None = _opt(None, "PEM certificate chain (with --tls-key: serve TLS)", str)
    tls_key: str | None = _opt(None, "PEM private key", str)
    token: str | None = _opt(None, "require 'authorization: Bearer TOKEN' (prefer --token-file or "
                             "VIEWPLAN_TOKEN: a command line is visible to every local user)", str)
    ray: str | None = _opt(None, "run jobs as tasks on the Ray cluster at host:port (or auto); needs the ray extra",
                           str)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith(("max_", "workers")) and not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"--{f.name.replace('_', '-')}: must be positive, got {v}")
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ValueError("--tls-cert and --tls-key go together")

    @property
    def max_mesh_bytes(self) -> int:
        return int(self.max_mesh_mb * (1 << 20))

    @property
    def max_store_bytes(self) -> int:
        return int(self.max_store_mb * (1 << 20))
