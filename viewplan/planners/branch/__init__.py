"""Branch and bound over views: can k views reach the RCC? A plan when yes, a proof when no.

The MILP's LP relaxation is weak on partial cover (RCC < 1: fractional views cover a little of
everything), so it rarely proves that one view fewer than the plan cannot reach the target. For
the small plans typical of such RCCs, a depth-first search over view sets does, using four facts:

- **branching**: some set Q of uncovered face classes weighs more than the area the RCC may leave
  uncovered (the slack), so a complete plan has a view on one of them; branch over those views,
  the sibling tried first excluded from the later ones (at RCC 1 one class is enough: set cover);
- **bound**: a view u added after the chosen set S and a view c adds at most
  ``gain(u | S) - w(u ∩ c ∩ uncovered)``, and that overlap is at least the pair's whole overlap
  ``w(u ∩ c)`` minus what S already covers of u or of c (submodularity; the pairwise overlaps are
  computed once);
- **last two views by the same rule**: with two views to go, the first runs over the views of the
  rarest uncovered classes and its partner over those of the rarest classes it leaves (below RCC 1
  over all views, by bound), each priced by bit sets over the uncovered classes, without updating
  the state. A word's set bits times its lightest and heaviest class weight bound what it holds
  (one popcount each, classes sorted by weight); most pairs are decided by those bounds alone;
- **the LP relaxation's bound, by its Lagrangian dual**, below RCC 1 at nodes with 3 to 8 views
  to go and for their children (:func:`lagrange`, :func:`child_bound`): prices on the uncovered classes bound
  what the remaining views add. The LP lets fractional views cover a little of everything, so at
  the root it proves little (turbine_rotor: 5 fractional views reach RCC 0.99, 7 are needed), but
  with a few views chosen it is far tighter than the sum of the best gains, and it prunes most
  nodes with 3 or 4 views to go outright.

Weights are integers (areas scaled so the total is 2^52, at least 1 each): the search is exact and
a proof of "no" is not at the mercy of float summation order. The Lagrangian bound alone is summed
in floats, and prunes only below the need by a margin (:data:`LAG_EPS` of the total) far above
their rounding. Plans it finds are re-checked in floats.
"""

from .problem import Problem, prepare
from .search import FOUND, NONE, STOPPED, Search, replace_views, search

__all__ = ["FOUND", "NONE", "STOPPED", "Problem", "Search", "prepare", "replace_views", "search"]
