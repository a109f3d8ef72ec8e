from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class JobState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    JOB_STATE_UNSPECIFIED: _ClassVar[JobState]
    JOB_STATE_QUEUED: _ClassVar[JobState]
    JOB_STATE_RUNNING: _ClassVar[JobState]
    JOB_STATE_SUCCEEDED: _ClassVar[JobState]
    JOB_STATE_FAILED: _ClassVar[JobState]
    JOB_STATE_CANCELLED: _ClassVar[JobState]
JOB_STATE_UNSPECIFIED: JobState
JOB_STATE_QUEUED: JobState
JOB_STATE_RUNNING: JobState
JOB_STATE_SUCCEEDED: JobState
JOB_STATE_FAILED: JobState
JOB_STATE_CANCELLED: JobState

class MeshHeader(_message.Message):
    __slots__ = ("filename", "total_size", "sha256")
    FILENAME_FIELD_NUMBER: _ClassVar[int]
    TOTAL_SIZE_FIELD_NUMBER: _ClassVar[int]
    SHA256_FIELD_NUMBER: _ClassVar[int]
    filename: str
    total_size: int
    sha256: str
    def __init__(self, filename: _Optional[str] = ..., total_size: _Optional[int] = ..., sha256: _Optional[str] = ...) -> None: ...

class UploadMeshRequest(_message.Message):
    __slots__ = ("header", "chunk")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    CHUNK_FIELD_NUMBER: _ClassVar[int]
    header: MeshHeader
    chunk: bytes
    def __init__(self, header: _Optional[_Union[MeshHeader, _Mapping]] = ..., chunk: _Optional[bytes] = ...) -> None: ...

class UploadMeshResponse(_message.Message):
    __slots__ = ("mesh_id", "already_stored", "faces", "vertices")
    MESH_ID_FIELD_NUMBER: _ClassVar[int]
    ALREADY_STORED_FIELD_NUMBER: _ClassVar[int]
    FACES_FIELD_NUMBER: _ClassVar[int]
    VERTICES_FIELD_NUMBER: _ClassVar[int]
    mesh_id: str
    already_stored: bool
    faces: int
    vertices: int
    def __init__(self, mesh_id: _Optional[str] = ..., already_stored: _Optional[bool] = ..., faces: _Optional[int] = ..., vertices: _Optional[int] = ...) -> None: ...

class Camera(_message.Message):
    __slots__ = ("position", "forward", "look_at", "up", "yfov_deg", "znear", "zfar")
    POSITION_FIELD_NUMBER: _ClassVar[int]
    FORWARD_FIELD_NUMBER: _ClassVar[int]
    LOOK_AT_FIELD_NUMBER: _ClassVar[int]
    UP_FIELD_NUMBER: _ClassVar[int]
    YFOV_DEG_FIELD_NUMBER: _ClassVar[int]
    ZNEAR_FIELD_NUMBER: _ClassVar[int]
    ZFAR_FIELD_NUMBER: _ClassVar[int]
    position: _containers.RepeatedScalarFieldContainer[float]
    forward: _containers.RepeatedScalarFieldContainer[float]
    look_at: _containers.RepeatedScalarFieldContainer[float]
    up: _containers.RepeatedScalarFieldContainer[float]
    yfov_deg: float
    znear: float
    zfar: float
    def __init__(self, position: _Optional[_Iterable[float]] = ..., forward: _Optional[_Iterable[float]] = ..., look_at: _Optional[_Iterable[float]] = ..., up: _Optional[_Iterable[float]] = ..., yfov_deg: _Optional[float] = ..., znear: _Optional[float] = ..., zfar: _Optional[float] = ...) -> None: ...

class CameraList(_message.Message):
    __slots__ = ("cameras",)
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    cameras: _containers.RepeatedCompositeFieldContainer[Camera]
    def __init__(self, cameras: _Optional[_Iterable[_Union[Camera, _Mapping]]] = ...) -> None: ...

class CameraSpec(_message.Message):
    __slots__ = ("generator", "list")
    GENERATOR_FIELD_NUMBER: _ClassVar[int]
    LIST_FIELD_NUMBER: _ClassVar[int]
    generator: str
    list: CameraList
    def __init__(self, generator: _Optional[str] = ..., list: _Optional[_Union[CameraList, _Mapping]] = ...) -> None: ...

class Intrinsics(_message.Message):
    __slots__ = ("width", "height", "yfov_deg")
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    YFOV_DEG_FIELD_NUMBER: _ClassVar[int]
    width: int
    height: int
    yfov_deg: float
    def __init__(self, width: _Optional[int] = ..., height: _Optional[int] = ..., yfov_deg: _Optional[float] = ...) -> None: ...

class JobSpec(_message.Message):
    __slots__ = ("mesh_id", "cameras", "intrinsics", "visibility_only", "method", "rcc", "seed", "episodes", "min_pixels", "time_limit", "prune", "visibility", "max_range", "max_incidence_deg", "min_resolution", "start", "views_per_face", "triangulation_angle", "beam_width", "protocol", "tour", "tour_start", "tour_closed", "tour_margin", "max_flight_length", "up", "ground", "min_altitude", "gimbal_pitch", "camera", "gsd_mm", "metres_per_unit", "min_clearance", "max_waypoints", "max_altitude")
    MESH_ID_FIELD_NUMBER: _ClassVar[int]
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    INTRINSICS_FIELD_NUMBER: _ClassVar[int]
    VISIBILITY_ONLY_FIELD_NUMBER: _ClassVar[int]
    METHOD_FIELD_NUMBER: _ClassVar[int]
    RCC_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MIN_PIXELS_FIELD_NUMBER: _ClassVar[int]
    TIME_LIMIT_FIELD_NUMBER: _ClassVar[int]
    PRUNE_FIELD_NUMBER: _ClassVar[int]
    VISIBILITY_FIELD_NUMBER: _ClassVar[int]
    MAX_RANGE_FIELD_NUMBER: _ClassVar[int]
    MAX_INCIDENCE_DEG_FIELD_NUMBER: _ClassVar[int]
    MIN_RESOLUTION_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    VIEWS_PER_FACE_FIELD_NUMBER: _ClassVar[int]
    TRIANGULATION_ANGLE_FIELD_NUMBER: _ClassVar[int]
    BEAM_WIDTH_FIELD_NUMBER: _ClassVar[int]
    PROTOCOL_FIELD_NUMBER: _ClassVar[int]
    TOUR_FIELD_NUMBER: _ClassVar[int]
    TOUR_START_FIELD_NUMBER: _ClassVar[int]
    TOUR_CLOSED_FIELD_NUMBER: _ClassVar[int]
    TOUR_MARGIN_FIELD_NUMBER: _ClassVar[int]
    MAX_FLIGHT_LENGTH_FIELD_NUMBER: _ClassVar[int]
    UP_FIELD_NUMBER: _ClassVar[int]
    GROUND_FIELD_NUMBER: _ClassVar[int]
    MIN_ALTITUDE_FIELD_NUMBER: _ClassVar[int]
    GIMBAL_PITCH_FIELD_NUMBER: _ClassVar[int]
    CAMERA_FIELD_NUMBER: _ClassVar[int]
    GSD_MM_FIELD_NUMBER: _ClassVar[int]
    METRES_PER_UNIT_FIELD_NUMBER: _ClassVar[int]
    MIN_CLEARANCE_FIELD_NUMBER: _ClassVar[int]
    MAX_WAYPOINTS_FIELD_NUMBER: _ClassVar[int]
    MAX_ALTITUDE_FIELD_NUMBER: _ClassVar[int]
    mesh_id: str
    cameras: CameraSpec
    intrinsics: Intrinsics
    visibility_only: bool
    method: str
    rcc: float
    seed: int
    episodes: int
    min_pixels: int
    time_limit: float
    prune: bool
    visibility: str
    max_range: float
    max_incidence_deg: float
    min_resolution: float
    start: str
    views_per_face: int
    triangulation_angle: _containers.RepeatedScalarFieldContainer[float]
    beam_width: int
    protocol: str
    tour: bool
    tour_start: _containers.RepeatedScalarFieldContainer[float]
    tour_closed: bool
    tour_margin: float
    max_flight_length: float
    up: str
    ground: str
    min_altitude: float
    gimbal_pitch: _containers.RepeatedScalarFieldContainer[float]
    camera: str
    gsd_mm: float
    metres_per_unit: float
    min_clearance: float
    max_waypoints: int
    max_altitude: float
    def __init__(self, mesh_id: _Optional[str] = ..., cameras: _Optional[_Union[CameraSpec, _Mapping]] = ..., intrinsics: _Optional[_Union[Intrinsics, _Mapping]] = ..., visibility_only: _Optional[bool] = ..., method: _Optional[str] = ..., rcc: _Optional[float] = ..., seed: _Optional[int] = ..., episodes: _Optional[int] = ..., min_pixels: _Optional[int] = ..., time_limit: _Optional[float] = ..., prune: _Optional[bool] = ..., visibility: _Optional[str] = ..., max_range: _Optional[float] = ..., max_incidence_deg: _Optional[float] = ..., min_resolution: _Optional[float] = ..., start: _Optional[str] = ..., views_per_face: _Optional[int] = ..., triangulation_angle: _Optional[_Iterable[float]] = ..., beam_width: _Optional[int] = ..., protocol: _Optional[str] = ..., tour: _Optional[bool] = ..., tour_start: _Optional[_Iterable[float]] = ..., tour_closed: _Optional[bool] = ..., tour_margin: _Optional[float] = ..., max_flight_length: _Optional[float] = ..., up: _Optional[str] = ..., ground: _Optional[str] = ..., min_altitude: _Optional[float] = ..., gimbal_pitch: _Optional[_Iterable[float]] = ..., camera: _Optional[str] = ..., gsd_mm: _Optional[float] = ..., metres_per_unit: _Optional[float] = ..., min_clearance: _Optional[float] = ..., max_waypoints: _Optional[int] = ..., max_altitude: _Optional[float] = ...) -> None: ...

class CreateJobRequest(_message.Message):
    __slots__ = ("spec",)
    SPEC_FIELD_NUMBER: _ClassVar[int]
    spec: JobSpec
    def __init__(self, spec: _Optional[_Union[JobSpec, _Mapping]] = ...) -> None: ...

class Progress(_message.Message):
    __slots__ = ("stage", "fraction", "episode", "current_views", "best_views")
    STAGE_FIELD_NUMBER: _ClassVar[int]
    FRACTION_FIELD_NUMBER: _ClassVar[int]
    EPISODE_FIELD_NUMBER: _ClassVar[int]
    CURRENT_VIEWS_FIELD_NUMBER: _ClassVar[int]
    BEST_VIEWS_FIELD_NUMBER: _ClassVar[int]
    stage: str
    fraction: float
    episode: int
    current_views: int
    best_views: int
    def __init__(self, stage: _Optional[str] = ..., fraction: _Optional[float] = ..., episode: _Optional[int] = ..., current_views: _Optional[int] = ..., best_views: _Optional[int] = ...) -> None: ...

class Job(_message.Message):
    __slots__ = ("job_id", "state", "spec", "progress", "error", "created_at", "updated_at", "attempts", "n_cameras")
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    SPEC_FIELD_NUMBER: _ClassVar[int]
    PROGRESS_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_FIELD_NUMBER: _ClassVar[int]
    UPDATED_AT_FIELD_NUMBER: _ClassVar[int]
    ATTEMPTS_FIELD_NUMBER: _ClassVar[int]
    N_CAMERAS_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    state: JobState
    spec: JobSpec
    progress: Progress
    error: str
    created_at: float
    updated_at: float
    attempts: int
    n_cameras: int
    def __init__(self, job_id: _Optional[str] = ..., state: _Optional[_Union[JobState, str]] = ..., spec: _Optional[_Union[JobSpec, _Mapping]] = ..., progress: _Optional[_Union[Progress, _Mapping]] = ..., error: _Optional[str] = ..., created_at: _Optional[float] = ..., updated_at: _Optional[float] = ..., attempts: _Optional[int] = ..., n_cameras: _Optional[int] = ...) -> None: ...

class GetJobRequest(_message.Message):
    __slots__ = ("job_id",)
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    def __init__(self, job_id: _Optional[str] = ...) -> None: ...

class ListJobsRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListJobsResponse(_message.Message):
    __slots__ = ("jobs", "next_page_token")
    JOBS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    jobs: _containers.RepeatedCompositeFieldContainer[Job]
    next_page_token: str
    def __init__(self, jobs: _Optional[_Iterable[_Union[Job, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class DeleteJobRequest(_message.Message):
    __slots__ = ("job_id",)
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    def __init__(self, job_id: _Optional[str] = ...) -> None: ...

class DeleteJobResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class MeshInfo(_message.Message):
    __slots__ = ("mesh_id", "filename", "size", "faces", "vertices", "created_at")
    MESH_ID_FIELD_NUMBER: _ClassVar[int]
    FILENAME_FIELD_NUMBER: _ClassVar[int]
    SIZE_FIELD_NUMBER: _ClassVar[int]
    FACES_FIELD_NUMBER: _ClassVar[int]
    VERTICES_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_FIELD_NUMBER: _ClassVar[int]
    mesh_id: str
    filename: str
    size: int
    faces: int
    vertices: int
    created_at: float
    def __init__(self, mesh_id: _Optional[str] = ..., filename: _Optional[str] = ..., size: _Optional[int] = ..., faces: _Optional[int] = ..., vertices: _Optional[int] = ..., created_at: _Optional[float] = ...) -> None: ...

class ListMeshesRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListMeshesResponse(_message.Message):
    __slots__ = ("meshes", "next_page_token")
    MESHES_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    meshes: _containers.RepeatedCompositeFieldContainer[MeshInfo]
    next_page_token: str
    def __init__(self, meshes: _Optional[_Iterable[_Union[MeshInfo, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class DeleteMeshRequest(_message.Message):
    __slots__ = ("mesh_id",)
    MESH_ID_FIELD_NUMBER: _ClassVar[int]
    mesh_id: str
    def __init__(self, mesh_id: _Optional[str] = ...) -> None: ...

class DeleteMeshResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class CancelJobRequest(_message.Message):
    __slots__ = ("job_id",)
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    def __init__(self, job_id: _Optional[str] = ...) -> None: ...

class WatchJobRequest(_message.Message):
    __slots__ = ("job_id",)
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    def __init__(self, job_id: _Optional[str] = ...) -> None: ...

class JobEvent(_message.Message):
    __slots__ = ("job",)
    JOB_FIELD_NUMBER: _ClassVar[int]
    job: Job
    def __init__(self, job: _Optional[_Union[Job, _Mapping]] = ...) -> None: ...

class GetResultRequest(_message.Message):
    __slots__ = ("job_id", "include_visibility")
    JOB_ID_FIELD_NUMBER: _ClassVar[int]
    INCLUDE_VISIBILITY_FIELD_NUMBER: _ClassVar[int]
    job_id: str
    include_visibility: bool
    def __init__(self, job_id: _Optional[str] = ..., include_visibility: _Optional[bool] = ...) -> None: ...

class Result(_message.Message):
    __slots__ = ("method", "views", "lambdas", "coverage", "rcc", "n_views", "n_candidates", "seconds", "view_face_counts", "plan_json", "visibility_only", "order", "tour_length", "flights", "lower_bound", "optimal", "source", "episodes", "ms_per_episode")
    METHOD_FIELD_NUMBER: _ClassVar[int]
    VIEWS_FIELD_NUMBER: _ClassVar[int]
    LAMBDAS_FIELD_NUMBER: _ClassVar[int]
    COVERAGE_FIELD_NUMBER: _ClassVar[int]
    RCC_FIELD_NUMBER: _ClassVar[int]
    N_VIEWS_FIELD_NUMBER: _ClassVar[int]
    N_CANDIDATES_FIELD_NUMBER: _ClassVar[int]
    SECONDS_FIELD_NUMBER: _ClassVar[int]
    VIEW_FACE_COUNTS_FIELD_NUMBER: _ClassVar[int]
    PLAN_JSON_FIELD_NUMBER: _ClassVar[int]
    VISIBILITY_ONLY_FIELD_NUMBER: _ClassVar[int]
    ORDER_FIELD_NUMBER: _ClassVar[int]
    TOUR_LENGTH_FIELD_NUMBER: _ClassVar[int]
    FLIGHTS_FIELD_NUMBER: _ClassVar[int]
    LOWER_BOUND_FIELD_NUMBER: _ClassVar[int]
    OPTIMAL_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MS_PER_EPISODE_FIELD_NUMBER: _ClassVar[int]
    method: str
    views: _containers.RepeatedScalarFieldContainer[int]
    lambdas: _containers.RepeatedScalarFieldContainer[float]
    coverage: float
    rcc: float
    n_views: int
    n_candidates: int
    seconds: float
    view_face_counts: _containers.RepeatedScalarFieldContainer[int]
    plan_json: str
    visibility_only: bool
    order: _containers.RepeatedScalarFieldContainer[int]
    tour_length: float
    flights: _containers.RepeatedCompositeFieldContainer[Flight]
    lower_bound: int
    optimal: bool
    source: str
    episodes: int
    ms_per_episode: float
    def __init__(self, method: _Optional[str] = ..., views: _Optional[_Iterable[int]] = ..., lambdas: _Optional[_Iterable[float]] = ..., coverage: _Optional[float] = ..., rcc: _Optional[float] = ..., n_views: _Optional[int] = ..., n_candidates: _Optional[int] = ..., seconds: _Optional[float] = ..., view_face_counts: _Optional[_Iterable[int]] = ..., plan_json: _Optional[str] = ..., visibility_only: _Optional[bool] = ..., order: _Optional[_Iterable[int]] = ..., tour_length: _Optional[float] = ..., flights: _Optional[_Iterable[_Union[Flight, _Mapping]]] = ..., lower_bound: _Optional[int] = ..., optimal: _Optional[bool] = ..., source: _Optional[str] = ..., episodes: _Optional[int] = ..., ms_per_episode: _Optional[float] = ...) -> None: ...

class Flight(_message.Message):
    __slots__ = ("views", "length")
    VIEWS_FIELD_NUMBER: _ClassVar[int]
    LENGTH_FIELD_NUMBER: _ClassVar[int]
    views: _containers.RepeatedScalarFieldContainer[int]
    length: float
    def __init__(self, views: _Optional[_Iterable[int]] = ..., length: _Optional[float] = ...) -> None: ...

class VisibilityChunk(_message.Message):
    __slots__ = ("offset", "total_size", "data")
    OFFSET_FIELD_NUMBER: _ClassVar[int]
    TOTAL_SIZE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    offset: int
    total_size: int
    data: bytes
    def __init__(self, offset: _Optional[int] = ..., total_size: _Optional[int] = ..., data: _Optional[bytes] = ...) -> None: ...

class ResultChunk(_message.Message):
    __slots__ = ("result", "visibility")
    RESULT_FIELD_NUMBER: _ClassVar[int]
    VISIBILITY_FIELD_NUMBER: _ClassVar[int]
    result: Result
    visibility: VisibilityChunk
    def __init__(self, result: _Optional[_Union[Result, _Mapping]] = ..., visibility: _Optional[_Union[VisibilityChunk, _Mapping]] = ...) -> None: ...
