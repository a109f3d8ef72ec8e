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


def value_scatter(agent) -> dict:
    """The states the greedy policy visits from every start: ``estimated`` (n,) values, ``actual``
    (n,) returns, ``initial`` (n,) bool (one-view states, the starts), and the ``chosen`` start
    (highest estimated value, the paper's) and the ``best`` starts (shortest rollouts) as
    (actual, estimated) pairs. The actual return of a state k transitions from the end is -(k + 1):
    -1 per view added, and the terminal target -1 of the algorithm boxes."""
    starts = np.unique(agent.env.starts)
    seen: dict[tuple, float] = {}
    lengths = {}
    for c in starts:
        views, _ = rollout(agent, int(c))
        lengths[int(c)] = len(views)
        for k in range(1, len(views) + 1):
            seen.setdefault(tuple(sorted(views[:k])), -(len(views) - k + 1))
    states = list(seen)
    value = {int(c): start_value(agent, int(c)) for c in starts}
    chosen = max(value, key=value.get)
    shortest = min(lengths.values())
    return {"estimated": np.array([policy_value(agent, s) for s in states]),
            "actual": np.array([seen[s] for s in states], dtype=float),
            "initial": np.array([len(s) == 1 for s in states]),
            "chosen": (-float(lengths[chosen]), value[chosen]),
            "best": [(-float(shortest), value[c]) for c, n in lengths.items() if n == shortest]}


#: The agents Figure 6 shows, as the paper does (SARSA on its cat, TD on its duck).
FIGURE6_AGENTS = ("sarsa", "td")


def value_summary(scatter: dict) -> dict:
    """What Figure 6 shows of one agent, as numbers (``results.json``'s ``fig6``): the views of the
    rollout from the start it chose and from the best starts, the states and starts drawn, and the
    mean of estimated less actual return (positive: optimistic)."""
    return {"chosen_views": int(round(-scatter["chosen"][0])), "best_views": int(round(-scatter["best"][0][0])),
            "states": len(scatter["actual"]), "starts": int(scatter["initial"].sum()),
            "mean_error": round(float(np.mean(scatter["estimated"] - scatter["actual"])), 3)}


def _bars(ax, actual, estimated, offset: float, colour: str, label: str) -> None:
    """Mean (marker), standard deviation (thick bar) and range (thin bar) of the estimates per actual return."""
    for i, r in enumerate(np.unique(actual)):
        e = estimated[actual == r]
        x = r + offset
        ax.vlines(x, e.min(), e.max(), color=colour, lw=0.8)
        ax.vlines(x, e.mean() - e.std(), e.mean() + e.std(), color=colour, lw=4, alpha=0.6)
        ax.plot(x, e.mean(), "o", color=colour, ms=4, label=label if i == 0 else None)


def write_value_scatter(scatters: dict, path, title: str = "") -> Path:
    """Fig. 6 as the paper draws it, one panel per agent (``scatters``: name -> its
    :func:`value_scatter`): for
    each actual return, the mean, standard deviation and range of the estimated values of the
    states with that return, the initial (one-view) states apart, the start the policy chose
    (highest estimate) and the best starts (shortest rollouts) marked, every start rolled out."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(scatters), figsize=(5.2 * len(scatters), 5), squeeze=False)
    for ax, (name, d) in zip(axes[0], scatters.items(), strict=True):
        est, act, first = d["estimated"], d["actual"], d["initial"]
        _bars(ax, act[~first], est[~first], -0.12, "#0072b2", "later states")
        _bars(ax, act[first], est[first], 0.12, "#e69f00", "initial states (starts)")
        bx, by = zip(*d["best"], strict=True)
        ax.plot(bx, by, "D", mfc="none", mec="#009e73", ms=8, label="best starts (shortest rollout)")
        ax.plot(*d["chosen"], "*", color="#d55e00", ms=13, label="start the policy chose (highest estimate)")
        lo, hi = min(act.min(), est.min()) - 0.5, max(act.max(), est.max()) + 0.5
        ax.plot([lo, hi], [lo, hi], "k--", lw=1, label="estimated = actual")
        ax.set(xlabel="actual return (views to go, negated)", ylabel="estimated return", xlim=(lo, hi),
               ylim=(lo, hi), title=f"{name}: {len(act)} states, {int(first.sum())} starts")
        ax.legend(loc="upper left", fontsize=7)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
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
