# Headless viewplan service. Bookworm is pinned: Mesa 25.1 removed OSMesa.
FROM python:3.11-slim-bookworm

RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libosmesa6 \
    && rm -rf /var/lib/apt/lists/*

ENV PYOPENGL_PLATFORM=osmesa \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    PYTHONUNBUFFERED=1

WORKDIR /opt/viewplan
COPY pyproject.toml README.md ./
COPY viewplan ./viewplan
COPY server ./server
COPY client ./client
COPY viewplan_ray ./viewplan_ray
COPY proto ./proto
COPY scripts ./scripts
# the same install path as CI: scripts/setup.sh (apt step already satisfied above); a service has
# no use for the 3D viewer, so no Node.js
RUN bash scripts/setup.sh --no-viewer && ln -s /opt/viewplan/.venv/bin/viewplan /opt/viewplan/.venv/bin/viewplan-client /usr/local/bin/

RUN useradd --create-home --uid 10001 viewplan && mkdir /data && chown viewplan /data
USER viewplan
VOLUME /data
EXPOSE 50051

HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD viewplan-client health --address 127.0.0.1:50051 || exit 1

ENTRYPOINT ["viewplan", "serve", "--address", "0.0.0.0:50051", "--data-dir", "/data"]
CMD ["--workers", "1"]
