"""A real server for the service tests: in this process (``InProcess``) or as a subprocess
(``Server``, for kill -9 and signals), on a free loopback port."""

import hashlib
import re
import signal
import subprocess
import sys

import grpc

from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

#: A job small enough to finish in about a second.
SMALL = dict(cameras="sphere:20", width=96, height=72)


class Server:
    def __init__(self, data_dir, *extra):
        self.proc = subprocess.Popen([sys.executable, "-m", "viewplan_server", "--address", "127.0.0.1:0",
                                      "--data-dir", str(data_dir), *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        line = self.proc.stdout.readline()
        match = re.search(r"listening on (127\.0\.0\.1:\d+)", line)
        assert match, line
        self.address = match.group(1)
        self.first_line = line

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            self.proc.wait(timeout=30)


class InProcess:
    """The server built by ``create_server`` on 127.0.0.1:0 in this process (its jobs still run in
    worker processes); subprocess servers remain for kill -9 and SIGTERM."""

    def __init__(self, data_dir, **options):
        from viewplan_server.config import ServerConfig
        from viewplan_server.main import create_server, start

        self.server, port, self.parts = create_server("127.0.0.1:0", ServerConfig(data_dir=str(data_dir), **options))
        assert port > 0
        self.address = f"127.0.0.1:{port}"
        start(self.server, self.parts)

    def stop(self):
        from viewplan_server.main import stop

        stop(self.server, self.parts, grace=1.0)


def raw_upload(address, data, filename, sha=None, size=None):
    stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(address))
    head = pb.MeshHeader(filename=filename, total_size=len(data) if size is None else size,
                         sha256=sha or hashlib.sha256(data).hexdigest())
    return stub.UploadMesh(iter([pb.UploadMeshRequest(header=head), pb.UploadMeshRequest(chunk=data)]))
