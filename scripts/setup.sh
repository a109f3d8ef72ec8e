#!/usr/bin/env bash
# Set up viewplan in ./.venv on Debian 12: system packages (as root, when missing), then pip.
# Usage: scripts/setup.sh [--dev | --no-viewer]
#   --dev        also the test tools: pytest, Chromium for the viewer's test, the Node.js client's packages
#   --no-viewer  no Node.js and no 3D viewer (the service image)
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-}"

need=()
dpkg -s libosmesa6 >/dev/null 2>&1 || need+=(libosmesa6)
python3 -c 'import venv, ensurepip' >/dev/null 2>&1 || need+=(python3-venv python3-pip)
if [ "$mode" != "--no-viewer" ]; then
    command -v node >/dev/null 2>&1 || need+=(nodejs)      # bundles the viewer (viewer/); the Node.js client
    command -v npm >/dev/null 2>&1 || need+=(npm)
fi
if [ "$mode" = "--dev" ]; then
    command -v openssl >/dev/null 2>&1 || need+=(openssl)  # the TLS test makes a throwaway certificate
    command -v chromium >/dev/null 2>&1 || need+=(chromium) # the viewer's test opens its page headless
fi
if [ ${#need[@]} -gt 0 ]; then
    if [ "$(id -u)" -ne 0 ]; then
        echo "setup: missing ${need[*]}; run as root or: sudo apt-get install -y ${need[*]}" >&2
        exit 1
    fi
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
if [ "$mode" = "--dev" ]; then
    .venv/bin/python -m pip install -q -e ".[dev,ray]"
    (cd examples/node && npm ci --no-audit --no-fund --loglevel=error)
else
    .venv/bin/python -m pip install -q -e .
fi
if [ "$mode" != "--no-viewer" ]; then
    (cd viewer && npm ci --no-audit --no-fund --loglevel=error && npm run --silent build >/dev/null)
fi
