"""The Plan record every planner returns, and the RCC rule they share."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

#: Relative slack on the RCC test below 1, so float summation order never decides it.
RCC_TOLERANCE = 1e-9


def meets(coverage: float, rcc: float) -> bool:
    """Whether a cover meets the RCC; nothing covered never does, so a plan has at least one view
    however small the RCC. RCC 1 takes every coverable face: ``coverage`` is exactly 1.0 then and
    only then (:func:`viewplan.coverage.relative`), so no slack lets a sliver face go."""
    if rcc >= 1.0:
        return coverage >= 1.0
    return coverage > 0 and coverage >= rcc - RCC_TOLERANCE


@dataclass
class Plan:
    """A self-describing plan: which views, in which order, how good, and how it was found."""

    method: str
    views: list[int]
    coverage: float
    rcc: float
    n_candidates: int
    seconds: float = 0.0
    lambdas: list[float] | None = None
    optimal: bool | None = None
    lower_bound: int | None = None
    lp_bound: float | None = None
    source: str | None = None  # agents: which of policy | best-episode | greedy won
    found_by: str | None = None  # best: which component found the plan
    history: list | None = None  # best: [seconds, best n_views, proven bound] at each improvement
    episodes: int | None = None
    ms_per_episode: float | None = None
    trace: list[str] = field(default_factory=list)
    params: dict = field(default_factory=dict)
    mesh_hash: str = ""
    camera_hash: str = ""

    @property
    def n_views(self) -> int:
        return len(self.views)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["n_views"] = self.n_views
        if self.lower_bound is not None:
            d["gap"] = self.n_views - self.lower_bound
        return {k: v for k, v in d.items() if v is not None}
