"""What ``viewplan report`` runs: :class:`ReportSpec` and its defaults (light: the CLI reads it at start-up)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..errors import InvalidInputError
from ..spec import JobSpec

#: ``AGENT:paper`` rows plan with the paper's protocol (the policy alone), plain agent rows with ours.
TABLE_METHODS = ("greedy", "alternating", "sarsa:paper", "watkins-q:paper", "td:paper", "sarsa", "watkins-q", "td",
                 "multistart-greedy", "textbook-greedy", "exact")
FIG8_RCCS = (1.0, 0.98, 0.96, 0.94, 0.92)
#: Where the report departs from :class:`viewplan.spec.JobSpec`'s defaults: the paper's 300-ish
#: candidates at a resolution and budget a two-core machine finishes in hours.
REPORT_DEFAULTS = {"cameras": "sphere:300", "width": 320, "height": 240, "episodes": 2000}


@dataclass(frozen=True)
class ReportSpec:
    """One report over a set of meshes: the rows of Table 1 and the re-planned RCCs of Figure 8.

    A plain value (it travels to Ray tasks); ``viewplan report``'s flags build one.
    """

    #: Visibility, RCC, episodes, seed and time limit every row shares (``mesh`` unused); an
    #: agent trains its whole episode budget, and ``time_limit`` is the exact solver's.
    base: JobSpec = field(default_factory=lambda: JobSpec(**REPORT_DEFAULTS))
    #: Table rows, in order: method names, ``AGENT:paper`` for the paper's protocol.
    methods: tuple[str, ...] = TABLE_METHODS
    #: RCC 0.99 for the paper's first group of objects and 1.0 for the rest, by the ``object`` column
    #: of a ``MANIFEST.tsv`` beside the mesh; ``base.rcc`` for a mesh it does not name.
    paper_rcc: bool = False
    #: Mesh file stem -> episodes per agent on that mesh (others: ``base.episodes``).
    episodes_for: dict = field(default_factory=dict)
    #: RCCs that Figure 8 re-plans each method at (the table's RCC is reused, not re-planned).
    fig8_rccs: tuple[float, ...] = FIG8_RCCS
    #: Episodes per agent at each Figure 8 RCC.
    fig8_episodes: int = 300
    #: Seconds the exact solver gets at each Figure 8 RCC.
    fig8_time_limit: float = 10.0

    def __post_init__(self):
        from .. import registry

        for m in self.methods:
            registry.parse(split_method(m)[0])
        for rcc in self.fig8_rccs:
            registry.check_rcc(rcc)
        if not (isinstance(self.fig8_episodes, int) and self.fig8_episodes >= 0):
            raise InvalidInputError(f"must be an integer >= 0, got {self.fig8_episodes!r}", "fig8_episodes")
        if not (self.fig8_time_limit > 0):
            raise InvalidInputError(f"must be a positive number of seconds, got {self.fig8_time_limit!r}",
                                    "fig8_time_limit")

    def episodes(self, stem: str) -> int | None:
        """Episodes per agent on the mesh of that file stem."""
        return self.episodes_for.get(stem, self.base.episodes)


def split_method(key: str) -> tuple[str, str]:
    """A report method key -> (planning method, agents' protocol): ``td:paper`` -> (``td``, ``paper``)."""
    from .. import registry

    name, _, protocol = key.partition(":")
    if protocol == "paper" and name in registry.AGENTS:
        return name, "paper"
    return key, "product"


def episodes_for(items) -> dict[str, int]:
    """``--episodes-for NAME=N ...`` -> {mesh name: episodes per agent}."""
    out = {}
    for item in items or ():
        name, _, n = item.partition("=")
        if not name or not n.isdigit():
            raise InvalidInputError(f"expected NAME=EPISODES (a mesh file's stem and a count >= 0), got {item!r}",
                                    "episodes_for")
        out[name] = int(n)
    return out
