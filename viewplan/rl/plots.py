"""Learning plots of a trained agent: Fig. 7 style learning curve, Fig. 9 style returns, and the
Fig. 6 scatter of estimated against actual returns of the states the policy visits."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .planning import rollout, start_value
from .td import TD


def policy_value(agent, s: tuple) -> float:
    """The agent's estimate of state s under its greedy policy: v(s), or max over λ of q(s, λ)."""
    if isinstance(agent, TD):
        return agent.v(s)
    return max(agent.q(s, a) for a in range(len(agent.config.lambdas)))


def value_scatter(agent, max_starts: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """(n,), (n,): estimated value and actual return of every state the greedy policy visits from
    (up to ``max_starts`` evenly spread) starts. The actual return of a state k transitions from
    the end is -(k + 1): -1 per view added, and the terminal target -1 of the algorithm boxes."""
    starts = agent.env.starts
    starts = starts[np.linspace(0, len(starts) - 1, min(max_starts, len(starts))).astype(int)]
    seen: dict[tuple, float] = {}
    for c in np.unique(starts):
        views, _ = rollout(agent, int(c))
        for k in range(1, len(views) + 1):
            seen.setdefault(tuple(sorted(views[:k])), -(len(views) - k + 1))
    states = list(seen)
    return np.array([policy_value(agent, s) for s in states]), np.array([seen[s] for s in states], dtype=float)


def write_value_scatter(agent, path, title: str = "") -> Path:
    """Fig. 6: estimated against actual return of the visited states, with the line y = x."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    est, act = value_scatter(agent)
    fig, ax = plt.subplots(figsize=(5, 5))
    jitter = np.random.default_rng(0).uniform(-0.15, 0.15, len(act))  # integer returns overlap
    ax.scatter(act + jitter, est, s=8, alpha=0.5)
    lo, hi = min(act.min(), est.min()) - 0.5, max(act.max(), est.max()) + 0.5
    ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="estimated = actual")
    ax.set(xlabel="actual return (views to go, negated)", ylabel="estimated value", xlim=(lo, hi), ylim=(lo, hi),
           title=title or f"{agent.name}: estimated vs actual return, {len(act)} states")
    ax.legend(loc="upper left")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def write_plots(agent, plan_views: list[int], folder: Path) -> list[Path]:
    """Fig. 7 style learning curve and Fig. 9 style estimated-vs-actual return along the plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    h = np.asarray(agent.history, dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(h, lw=0.5, alpha=0.4, label="views per episode")
    if len(h):
        w = max(1, len(h) // 50)
        ax.plot(np.arange(w - 1, len(h)), np.convolve(h, np.ones(w) / w, mode="valid"), lw=2,
                label=f"moving average ({w})")
    ax.set(xlabel="episode", ylabel="views", title=f"{agent.name}: learning curve")
    ax.legend()
    curve = folder / f"{agent.name}_learning_curve.png"
    fig.savefig(curve, dpi=120, bbox_inches="tight")
    plt.close(fig)

    states = [tuple(sorted(plan_views[:k])) for k in range(1, len(plan_views) + 1)]
    estimated = [start_value(agent, s[0]) if len(s) == 1 else policy_value(agent, s) for s in states]
    actual = [-(len(plan_views) - k + 1) for k in range(1, len(plan_views) + 1)]  # terminal target -1 included
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(1, len(states) + 1), actual, "o-", label="actual return")
    ax.plot(range(1, len(states) + 1), estimated, "s--", label="estimated value")
    ax.set(xlabel="views chosen", ylabel="return", title=f"{agent.name}: estimated vs actual return")
    ax.legend()
    ret = folder / f"{agent.name}_returns.png"
    fig.savefig(ret, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return [curve, ret]
