"""Property-based fuzzing of every RPC against a real in-process server on a loopback port.

Requests are drawn from the proto's own field types (extreme numbers, NaN and infinities, long and
odd strings, garbage bytes, stored and unknown ids); every answer must carry a documented status
code, no reply may hold a non-finite number or an internal detail, the server stays SERVING and a
normal job still succeeds afterwards. Derandomized and bounded, so the run is the same every time.
"""

import hashlib
import json
import math

import grpc
import pytest
import trimesh
from google.protobuf import descriptor as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import viewplan_client as vcl
from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from .serving import SMALL, InProcess

#: What any RPC may answer with; WatchJob and GetResult may also outlast the client's deadline.
DOCUMENTED = {grpc.StatusCode.OK, grpc.StatusCode.INVALID_ARGUMENT, grpc.StatusCode.NOT_FOUND,
              grpc.StatusCode.FAILED_PRECONDITION, grpc.StatusCode.RESOURCE_EXHAUSTED}
STREAMING_EXTRA = {grpc.StatusCode.DEADLINE_EXCEEDED}
EXAMPLES, UPLOADS = 80, 15  # per RPC, and upload streams (fewer: each valid one is parsed in a child process)

KNOWN: dict = {}  # ids of the stored mesh and a finished job, filled by the fixture

SPECIAL = st.sampled_from(["sphere:10", "hemisphere:4", "surface:3", "sphere:0", "sphere:99999999999", "sphere:-1",
                     "/etc/passwd", "cams.json/", "../../viewplan.sqlite3", "greedy", "td", "best", "exact",
                     "lambda-greedy:1e308", "lambda-greedy:nan", "pixels", "surface", "value", "paper", "[" * 100_000,
                     ("[" * 100_000).encode().hex(), json.dumps([1e308 * 10, "x"]).encode().hex(),
                     "\x00", "ply", "a.ply", "x.gltf", "%s%n", "\u202e", ""])
STRINGS = st.one_of(SPECIAL, SPECIAL, SPECIAL, SPECIAL, st.text(max_size=40),
                    st.text(alphabet=st.characters(codec="utf-8"), min_size=1000, max_size=5000),
                    st.builds(lambda: KNOWN.get("mesh_id", "")), st.builds(lambda: KNOWN.get("job_id", "")))
FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, 1e-300, 5e-324, 1e155, 1e308, -1e308, 0.5, 1.0, 60.0, 179.99]))


def ints(lo: int, hi: int):
    return st.one_of(st.integers(lo, hi), st.sampled_from(sorted({lo, hi, max(lo, 0), 1, 3, 20, 1000})))


SCALARS = {
    pd.FieldDescriptor.TYPE_DOUBLE: FLOATS, pd.FieldDescriptor.TYPE_FLOAT: FLOATS,
    pd.FieldDescriptor.TYPE_UINT32: ints(0, 2**32 - 1), pd.FieldDescriptor.TYPE_UINT64: ints(0, 2**64 - 1),
    pd.FieldDescriptor.TYPE_INT32: ints(-2**31, 2**31 - 1), pd.FieldDescriptor.TYPE_INT64: ints(-2**63, 2**63 - 1),
    pd.FieldDescriptor.TYPE_BOOL: st.booleans(), pd.FieldDescriptor.TYPE_STRING: STRINGS,
    pd.FieldDescriptor.TYPE_BYTES: st.binary(max_size=2000),
}


def messages(desc: pd.Descriptor, depth: int = 0):
    """Messages of type ``desc``: each field set or not, a oneof holding at most one member."""
    cls = getattr(pb, desc.name)

    def value(f: pd.FieldDescriptor):
        if f.type == pd.FieldDescriptor.TYPE_MESSAGE:
            one = messages(f.message_type, depth + 1) if depth < 3 else st.just(getattr(pb, f.message_type.name)())
        elif f.type == pd.FieldDescriptor.TYPE_ENUM:
            one = st.sampled_from([v.number for v in f.enum_type.values])
        else:
            one = SCALARS[f.type]
        if f.is_repeated:
            return st.lists(one, max_size=4 if f.type == pd.FieldDescriptor.TYPE_MESSAGE else 5)
        return one

    fields = {f.name: value(f) for f in desc.fields}
    groups = [[f.name for f in o.fields] for o in desc.oneofs if len(o.fields) > 1]  # not proto3 optional

    @st.composite
    def build(draw):
        chosen = {}
        in_oneof = {name for g in groups for name in g}
        for g in groups:
            name = draw(st.sampled_from([None, *g]))
            if name:
                chosen[name] = draw(fields[name])
        for name, strategy in fields.items():
            if name not in in_oneof and draw(st.booleans()):
                chosen[name] = draw(strategy)
        return cls(**chosen)

    return build()


def uploads():
    """Upload streams: drawn messages, or a header whose size and digest match drawn content."""
    drawn = st.lists(messages(pb.UploadMeshRequest.DESCRIPTOR), max_size=4)

    @st.composite
    def consistent(draw):
        data = draw(st.one_of(st.binary(max_size=3000), st.sampled_from([
            b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", b"v 0 0 0\nv 1e309 0 0\nv 0 1 0\nf 1 2 3\n",
            b"v 0 0 0\nf 1 2 9\n", b"ply\nformat ascii 1.0\nelement vertex 99999999\nend_header\n", b"solid x\n"])))
        name = draw(st.sampled_from(["m.obj", "m.ply", "m.stl", "m.off", "m.glb", "m.gltf", "m.OBJ"]))
        head = pb.MeshHeader(filename=name, total_size=len(data), sha256=hashlib.sha256(data).hexdigest())
        return [pb.UploadMeshRequest(header=head), pb.UploadMeshRequest(chunk=data)]

    return st.one_of(drawn, consistent())


pytestmark = pytest.mark.xdist_group("fuzz")  # every test shares one fuzzed server


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory, compiled_kernels):
    data = tmp_path_factory.mktemp("fuzz")
    s = InProcess(data / "data", workers=1, max_queued=4, max_job_seconds=30, max_job_pixels=2e5)
    with vcl.Client(s.address) as c:
        KNOWN["mesh_id"] = c.upload_mesh(trimesh.creation.icosphere(subdivisions=2))
        KNOWN["job_id"] = c.create_job(KNOWN["mesh_id"], **SMALL)
        assert c.wait(KNOWN["job_id"], timeout=120)["state"] == "succeeded"
    yield s, str(data)
    s.stop()


def check(err_or_reply, allowed, data_dir: str) -> None:
    if isinstance(err_or_reply, grpc.RpcError):
        code, details = err_or_reply.code(), err_or_reply.details() or ""
        assert code in allowed, (code, details)
        assert "Traceback" not in details and "Error(" not in details and data_dir not in details, details
        return
    for reply in err_or_reply:
        text = str(reply)
        assert "nan" not in text.split() and "inf" not in text.split(), text[:400]
        if isinstance(reply, pb.ResultChunk) and reply.WhichOneof("part") == "result":
            json.loads(reply.result.plan_json, parse_constant=lambda c: pytest.fail(f"{c} in plan_json"))
            assert all(math.isfinite(x) for x in (reply.result.coverage, reply.result.tour_length))


def call(method, request, streaming: bool, timeout: float = 2.0):
    try:
        if streaming:
            return list(method(request, timeout=timeout))
        return [method(request, timeout=30)]
    except grpc.RpcError as err:
        return err


UNARY = [name for name, m in pb.DESCRIPTOR.services_by_name["ViewPlanner"].methods_by_name.items()
         if not m.client_streaming]


@pytest.mark.parametrize("rpc", UNARY)
def test_every_rpc_answers_drawn_requests_with_documented_codes(fuzzed, rpc):
    s, data_dir = fuzzed
    method_desc = pb.DESCRIPTOR.services_by_name["ViewPlanner"].methods_by_name[rpc]
    stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))
    method = getattr(stub, rpc)

    @settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(messages(method_desc.input_type))
    def run(request):
        streaming = method_desc.server_streaming
        check(call(method, request, streaming), DOCUMENTED | (STREAMING_EXTRA if streaming else set()), data_dir)

    run()


def test_upload_streams_and_the_server_after_the_fuzz(fuzzed):
    s, data_dir = fuzzed
    stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))

    @settings(max_examples=UPLOADS, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(uploads())
    def run(stream):
        try:
            check([stub.UploadMesh(iter(stream), timeout=30)], DOCUMENTED, data_dir)
        except grpc.RpcError as err:
            check(err, DOCUMENTED, data_dir)

    run()
    with vcl.Client(s.address) as c:
        assert c.health() == "SERVING"
        for job in c.list_jobs():
            if job["state"] in ("queued", "running"):
                c.cancel(job["job_id"])
        mesh_id = c.upload_mesh(trimesh.creation.icosphere(subdivisions=2))  # the fuzz may have deleted it
        assert c.wait(c.create_job(mesh_id, **SMALL), timeout=120)["state"] == "succeeded"
