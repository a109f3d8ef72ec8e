"""Every planning method by name: what kind of planner runs it, which :class:`viewplan.spec.JobSpec`
fields it reads and whether it plans more than one view per face.

The one table that the spec's checks, the CLI's help, the dispatch of :func:`viewplan.methods.plan`
and the docs read. It imports no planner, so checking a JobSpec loads neither numba nor the agents.
Add a method here, then its ``kind``'s branch in :func:`viewplan.methods.plan` runs it.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from .errors import InvalidInputError

#: Seconds of planning a method with a time limit takes unless told (the JobSpec's and
#: :func:`viewplan.methods.plan`'s default).
TIME_LIMIT_S = 60.0
#: States per depth of ``best``'s beam search over λ sequences unless told.
BEAM_WIDTH = 8
#: Fields every method reads (beside ``mesh``, ``cameras`` and the visibility settings).
COMMON = ("rcc", "prune")
#: Fields the learning agents read.
AGENT_FIELDS = ("time_limit", "episodes", "seed", "start", "protocol", "model", "plots")


@dataclass(frozen=True)
class Method:
    name: str
    #: ``heuristic`` (greedy family, :func:`viewplan.planners.heuristic`), ``exact``, ``best`` or
    #: ``agent`` (:mod:`viewplan.rl`).
    kind: str
    summary: str
    #: JobSpec fields it reads beyond :data:`COMMON`.
    reads: tuple[str, ...] = ()
    #: Plans with ``views_per_face`` > 1.
    multiview: bool = False
    #: Takes an argument after a colon (``lambda-greedy:0.5``).
    argument: str | None = None

    @property
    def usage(self) -> str:
        return f"{self.name}:{self.argument}" if self.argument else self.name


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("greedy", "heuristic", "NBV with λ = 0 (Alg. 1): the most new area each step",
           ("views_per_face", "triangulation_angle"), multiview=True),
    Method("alternating", "heuristic", "NBV with λ alternating 0, 1, 0, ... (the paper's baseline)"),
    Method("lambda-greedy", "heuristic", "NBV with one fixed λ >= 0", argument="λ"),
    Method("textbook-greedy", "heuristic", "the most new area each step, no overlap rule"),
    Method("multistart-greedy", "heuristic", "greedy from every start view, the best of them"),
    Method("exact", "exact", "the fewest views: reductions, then a MILP; proven optimal or a bound",
           ("time_limit", "views_per_face", "triangulation_angle"), multiview=True),
    Method("best", "best", "heuristics, a beam search over λ and a proof search at once; the best plan "
           "with its bound", ("time_limit", "beam_width", "views_per_face", "triangulation_angle"), multiview=True),
    Method("sarsa", "agent", "SARSA(λ) choosing λ at each step (section 3.3)", AGENT_FIELDS),
    Method("watkins-q", "agent", "Watkins-Q(λ) choosing λ at each step (Alg. 2)", AGENT_FIELDS),
    Method("td", "agent", "TD(λ) on state values choosing λ at each step (Alg. 3)", AGENT_FIELDS),
)}
AGENTS = tuple(name for name, m in METHODS.items() if m.kind == "agent")


def parse(method: str) -> tuple[Method, float | None]:
    """``'lambda-greedy:0.5'`` -> (its Method, 0.5), ``'td'`` -> (its Method, None)."""
    name, colon, arg = str(method).partition(":")
    m = METHODS.get(name)
    if m is None or (colon and m.argument is None):
        raise InvalidInputError(f"unknown method {method!r}; use one of "
                                f"{', '.join(m.usage for m in METHODS.values())}", "method")
    if m.argument is None:
        return m, None
    try:
        lam = float(arg)
    except ValueError:
        raise InvalidInputError(f"{name} needs a number, as in {name}:0.5 (got {method!r})", "method") from None
    if not (0 <= lam < math.inf):
        raise InvalidInputError(f"λ must be a finite number >= 0, got {arg}", "method")
    return m, lam


def check_rcc(rcc) -> float:
    """A relative coverage criterion: a number in (0, 1]."""
    if not isinstance(rcc, numbers.Real) or isinstance(rcc, bool):
        raise InvalidInputError(f"must be a number in (0, 1], got {rcc!r}", "rcc")
    value = float(rcc)
    if not (math.isfinite(value) and 0.0 < value <= 1.0):
        raise InvalidInputError(f"must lie in (0, 1], got {rcc!r}", "rcc")
    return value


def check_views_per_face(method: Method, k: int) -> None:
    """More than one view per face works with the :attr:`Method.multiview` methods only."""
    if k > 1 and not method.multiview:
        names = ", ".join(m.name for m in METHODS.values() if m.multiview)
        raise InvalidInputError(f"more than one view per face works with {names}, not {method.name} "
                                "(the paper's boundary term is for one)", "views_per_face")
