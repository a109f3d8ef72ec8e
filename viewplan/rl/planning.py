"""Training an agent, planning with its policy (section 4.2), model files.

Under the product protocol the returned plan is the best of three, so it is never worse than
greedy: the learned policy's plan, the best complete episode seen in training, and the purely
greedy plan. Under the paper's protocol it is the policy's plan from the start of highest
estimated value, nothing else.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np

from ..coverage import Instance
from ..errors import InvalidInputError, ModelFileError
from ..planners import coverage_of, heuristic
from ..planners.record import Plan
from .agent import Agent, Config
from .env import Transitions, ViewPlanningEnv
from .mlp import MLP
from .sarsa import Sarsa
from .td import TD
from .watkins_q import WatkinsQ

AGENT_CLASSES = {"sarsa": Sarsa, "watkins-q": WatkinsQ, "td": TD}
MODEL_FORMAT = 1


def instance_key(instance: Instance) -> str:
    """Identifies the candidate face sets a model was trained on."""
    h = hashlib.sha256(instance.mesh.hash.encode())
    h.update(np.ascontiguousarray(instance.seen.indptr, dtype="<i8").tobytes())
    h.update(np.ascontiguousarray(instance.seen.indices, dtype="<i8").tobytes())
    return h.hexdigest()


def make_agent(instance: Instance, method: str, rcc: float, config: Config, model=None,
               memo: Transitions | None = None) -> Agent:
    """``memo``: where the transitions are memoised (default: the one shared on the instance)."""
    if method not in AGENT_CLASSES:
        raise InvalidInputError(f"unknown agent {method!r}; use {', '.join(AGENT_CLASSES)}", "method")
    net = None
    if model is not None:
        net, saved = load_model(model, instance, method)
        config.hidden, config.lambdas = saved["hidden"], tuple(saved["lambdas"])
    env = ViewPlanningEnv(instance, rcc, config.lambdas, memo)
    return AGENT_CLASSES[method](env, config, net)


def rollout(agent: Agent, start: int) -> tuple[list[int], list[float]]:
    """Follow the learned policy from the single-view state {start} until the RCC is met."""
    env, s = agent.env, (int(start),)
    views, lambdas = [int(start)], []
    while not env.terminal(s):
        if isinstance(agent, TD):
            s_next, a, view, _ = agent.best_successor(s)
        else:
            a = agent.greedy_action(s)
            s_next, view = env.step(s, a)
        views.append(view)
        lambdas.append(agent.config.lambdas[a])
        s = s_next
    return views, lambdas


def start_value(agent: Agent, start: int) -> float:
    s = (int(start),)
    if isinstance(agent, TD):
        return agent.v(s)
    return max(agent.q(s, a) for a in range(len(agent.config.lambdas)))


def policy_plan(agent: Agent, start: str = "rollout") -> tuple[list[int], list[float], str]:
    """The paper picks the start of highest estimated value; ``rollout`` tries every start."""
    starts = agent.env.starts
    if start == "value":
        best = int(starts[int(np.argmax([start_value(agent, c) for c in starts]))])
        return (*rollout(agent, best), "value")
    plans = [rollout(agent, c) for c in starts]
    k = int(np.argmin([len(p[0]) for p in plans]))
    return (*plans[k], "rollout")


def train(instance: Instance, method: str, rcc: float, episodes: int | None = None, seed: int | None = None,
          model=None, progress: bool = False, callback=None, config: Config | None = None,
          time_limit: float | None = None, checkpoint=None) -> tuple[Agent, float]:
    """Train an agent for ``episodes`` or until ``time_limit`` seconds pass; returns it and the mean
    milliseconds per episode (``agent.episodes_done`` says how many ran).

    ``checkpoint`` (a path): resume from it when it holds this agent on this instance, and save
    the agent there every :data:`CHECKPOINT_S` seconds, so a restarted job goes on where it was."""
    config = config or Config()
    if episodes is not None:
        if int(episodes) < 0:
            raise InvalidInputError(f"must be >= 0, got {episodes}", "episodes")
        config.episodes = int(episodes)
    if seed is not None:
        config.seed = int(seed)
    agent = make_agent(instance, method, rcc, config, model)
    if checkpoint is not None:
        load_checkpoint(agent, instance, method, checkpoint)
    resumed = agent.episodes_done
    saved_at = [time.perf_counter()]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.episodes, desc=f"training {method}", unit="ep", leave=False, mininterval=0.5)

    def step(a: Agent):
        if bar is not None:
            bar.update(1)
            if a.episodes_done % 100 == 0:
                bar.set_postfix(views=a.history[-1], best=len(a.best_views))
        if callback is not None:
            callback(a)
        if checkpoint is not None and time.perf_counter() - saved_at[0] > CHECKPOINT_S:
            save_checkpoint(a, instance, method, checkpoint)
            saved_at[0] = time.perf_counter()

    start = time.perf_counter()
    agent.train(config.episodes - resumed, step, None if time_limit is None else start + time_limit)
    elapsed = time.perf_counter() - start
    if bar is not None:
        bar.close()
    return agent, 1000.0 * elapsed / max(agent.episodes_done - resumed, 1)


#: Seconds between training checkpoints.
CHECKPOINT_S = 3.0


def save_checkpoint(agent: Agent, instance: Instance, method: str, path) -> None:
    """Weights, random state and bookkeeping, written atomically."""
    meta = {"method": method, "instance": instance_key(instance), "episodes_done": agent.episodes_done,
            "rng": agent.rng.bit_generator.state, "best_views": agent.best_views, "best_lambdas": agent.best_lambdas}
    _write_npz(path, meta, theta=agent.net.theta, history=np.asarray(agent.history, dtype=np.int64))


def load_checkpoint(agent: Agent, instance: Instance, method: str, path) -> bool:
    """Restore ``agent`` from ``path`` when it holds the same agent on the same instance."""
    try:
        with np.load(path, allow_pickle=False) as z:
            theta, history, meta = z["theta"], z["history"], json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError):
        return False
    if meta["method"] != method or meta["instance"] != instance_key(instance) or theta.shape != agent.net.theta.shape:
        return False
    agent.net.theta[:] = theta
    agent.rng.bit_generator.state = meta["rng"]
    agent.episodes_done, agent.history = int(meta["episodes_done"]), [int(h) for h in history]
    agent.best_views, agent.best_lambdas = meta["best_views"], meta["best_lambdas"]
    return True


def plan_with_agent(instance: Instance, method: str, rcc: float, episodes: int | None = None,
                    seed: int | None = None, model=None, progress: bool = False,
                    start: str = "rollout", callback=None, config: Config | None = None,
                    protocol: str = "product", time_limit: float | None = None, checkpoint=None,
                    trained: tuple[Agent, float] | None = None) -> Plan:
    """Train, then return the best of the policy's plan, the best training episode and greedy
    (``protocol='product'``), or the policy's plan from the start of highest value alone
    (``'paper'``); ``params['policy_plan']`` keeps the policy's own views (for the learning plots).

    ``trained``: ``(agent, ms per episode)`` of an agent already trained on this instance and RCC
    (e.g. for the other protocol), planned with as it is."""
    t0 = time.perf_counter()
    if trained is not None:
        agent, ms = trained
    else:
        agent, ms = train(instance, method, rcc, episodes, seed, model, progress, callback, config, time_limit,
                          checkpoint)
    pviews, plambdas, how = policy_plan(agent, "value" if protocol == "paper" else start)
    candidates = [("policy", pviews, plambdas)]
    g = heuristic(instance, "greedy", rcc)
    if protocol != "paper":
        if agent.best_views is not None:
            candidates.append(("best-episode", agent.best_views, agent.best_lambdas))
        candidates.append(("greedy", g.views, g.lambdas))
    source, views, lambdas = min(candidates, key=lambda c: len(c[1]))  # first wins ties: policy first
    out = Plan(method=method, views=list(views), coverage=coverage_of(instance, views), rcc=rcc,
               n_candidates=instance.n_views, lambdas=list(lambdas), source=source,
               episodes=agent.episodes_done, ms_per_episode=ms,
               params={**agent.config.to_dict(), "start": how, "protocol": protocol,
                       "episodes": agent.episodes_done,
                       "ms_per_episode": ms, "nbv_cache_hit_rate": agent.env.hit_rate,
                       "policy_views": len(pviews), "policy_plan": list(pviews), "greedy_views": g.n_views},
               trace=[f"policy {len(pviews)} views, best episode "
                      f"{len(agent.best_views) if agent.best_views else '-'}, greedy {g.n_views}: {source} wins"])
    if agent.episodes_done < agent.config.episodes:
        out.trace.append(f"training stopped at the time limit ({time_limit} s) after {agent.episodes_done} of "
                         f"{agent.config.episodes} episodes")
    out.seconds = time.perf_counter() - t0
    return out


def train_and_save(instance: Instance, method: str, rcc: float, out, **options) -> dict:
    agent, ms = train(instance, method, rcc, **options)
    save_model(agent, instance, method, out)
    return {"episodes": agent.episodes_done, "ms_per_episode": ms,
            "best_views": len(agent.best_views) if agent.best_views else None}


def save_model(agent: Agent, instance: Instance, method: str, path) -> None:
    meta = {"format": MODEL_FORMAT, "method": method, "n_views": instance.n_views,
            "instance": instance_key(instance), "hidden": agent.config.hidden,
            "lambdas": list(agent.config.lambdas), "episodes": agent.episodes_done, "rcc": agent.env.rcc}
    _write_npz(path, meta, theta=agent.net.theta)


def _write_npz(path, meta: dict, **arrays) -> None:
    """Arrays plus a JSON ``meta`` in one .npz, written to a temporary name and renamed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, meta=np.str_(json.dumps(meta)), **arrays)
    tmp.replace(path)


def load_model(path, instance: Instance, method: str) -> tuple[MLP, dict]:
    try:
        with np.load(path, allow_pickle=False) as z:
            theta, meta = z["theta"], json.loads(str(z["meta"]))
    except Exception as exc:
        raise ModelFileError(f"cannot read model {path}: {exc}") from None
    if meta.get("format") != MODEL_FORMAT:
        raise ModelFileError(f"{path}: unsupported model format {meta.get('format')!r}")
    if meta["method"] != method:
        raise ModelFileError(f"{path} holds a {meta['method']} model, not {method}")
    if meta["n_views"] != instance.n_views or meta["instance"] != instance_key(instance):
        raise ModelFileError(f"{path} was trained on another instance ({meta['n_views']} candidates)")
    n_in = instance.n_views + (0 if method == "td" else len(meta["lambdas"]))
    net = MLP(n_in, meta["hidden"])
    if theta.shape != net.theta.shape or not np.all(np.isfinite(theta)):
        raise ModelFileError(f"{path}: weights do not fit a {meta['hidden']}-unit network")
    net.theta[:] = theta
    return net, meta
