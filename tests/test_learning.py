"""Learning that can fail: literal transcriptions of Algorithms 2 and 3 (and SARSA) must give the
agents' parameters, and training must find a λ sequence that no greedy start finds."""

import numpy as np
import pytest

from viewplan import planners
from viewplan.rl import planning
from viewplan.rl.agent import Config
from viewplan.rl.env import ViewPlanningEnv

from .helpers import random_instance

ALPHA, MU, EPS = 0.01, 0.5, 0.3


# -- a dense, independent network: eq. 4 and its gradient (eq. 5) over full vectors
def unpack(theta, h, d):
    return theta[: h * d].reshape(h, d), theta[h * d: h * d + h], theta[h * d + h: h * d + 2 * h], theta[-1]


def q_hat(theta, x, h):
    W, b, w, b0 = unpack(theta, h, len(x))
    return b0 + w @ (1 / (1 + np.exp(-(W @ x + b))))


def grad_q(theta, x, h):
    W, b, w, _ = unpack(theta, h, len(x))
    sig = 1 / (1 + np.exp(-(W @ x + b)))
    g = w * sig * (1 - sig)
    return np.concatenate([np.outer(g, x).ravel(), g, sig, [1.0]])


def state_vector(s, n_views, action=None, n_actions=2):
    x = np.zeros(n_views + (n_actions if action is not None else 0))
    x[list(s)] = 1
    if action is not None:
        x[n_views + action] = 1
    return x


def add(s, c):
    return tuple(sorted(s + (c,)))


def nbv(env, s, a):
    return env.view(s, a)  # Alg. 1 on the memoised environment (checked in test_planners)


def watkins_q_box(env, theta, h, episodes, seed):
    """Algorithm 2 of the paper, line by line; returns θ and the number of trace cuts."""
    rng, n, cuts = np.random.default_rng(seed), env.n_views, 0

    def q(s, lam):
        return q_hat(theta, state_vector(s, n, lam), h)

    def choose(s):
        if rng.random() > EPS:  # "if random number > ε"
            return int(np.argmax([q(s, lam) for lam in (0, 1)])), False
        return int(rng.integers(2)), True

    for _ in range(episodes):
        c = int(rng.choice(env.starts))
        s, e, r = (c,), np.zeros_like(theta), -1.0
        lam, _ = choose(s)
        while True:
            e = e + grad_q(theta, state_vector(s, n, lam), h)
            delta = r - q(s, lam)
            if env.terminal(s):
                theta = theta + ALPHA * delta * e
                break
            c = nbv(env, s, lam)
            s = add(s, c)
            delta = delta + max(q(s, b) for b in (0, 1))
            theta = theta + ALPHA * delta * e
            lam, random = choose(s)
            if random:
                e, cuts = np.zeros_like(theta), cuts + 1
            else:
                e = MU * e
    return theta, cuts


def sarsa_box(env, theta, h, episodes, seed):
    """SARSA(λ), the on-policy counterpart (supplementary material): δ bootstraps on the action
    taken next, and the trace always decays."""
    rng, n = np.random.default_rng(seed), env.n_views

    def q(s, lam):
        return q_hat(theta, state_vector(s, n, lam), h)

    def choose(s):
        return int(np.argmax([q(s, b) for b in (0, 1)])) if rng.random() > EPS else int(rng.integers(2))

    for _ in range(episodes):
        s, e, r = (int(rng.choice(env.starts)),), np.zeros_like(theta), -1.0
        lam = choose(s)
        while True:
            e = e + grad_q(theta, state_vector(s, n, lam), h)
            delta = r - q(s, lam)
            if env.terminal(s):
                theta = theta + ALPHA * delta * e
                break
            s2 = add(s, nbv(env, s, lam))
            lam2 = choose(s2)
            delta = delta + q(s2, lam2)
            theta = theta + ALPHA * delta * e
            e = MU * e
            s, lam = s2, lam2
    return theta


def td_box(env, theta, h, episodes, seed):
    """Algorithm 3 of the paper, line by line: v̂ takes the state alone."""
    rng, n = np.random.default_rng(seed), env.n_views

    def v(s):
        return q_hat(theta, state_vector(s, n), h)

    for _ in range(episodes):
        c = int(rng.choice(env.starts))
        s, e, r = (c,), np.zeros_like(theta), -1.0
        while True:
            e = e + grad_q(theta, state_vector(s, n), h)
            delta = r - v(s)
            if env.terminal(s):
                theta = theta + ALPHA * delta * e
                break
            successors = [add(s, nbv(env, s, lam)) for lam in (0, 1)]
            s = successors[int(np.argmax([v(t) for t in successors]))]
            delta = delta + v(s)
            theta = theta + ALPHA * delta * e
            e = MU * e
    return theta


@pytest.mark.parametrize("method, box", [("watkins-q", watkins_q_box), ("sarsa", sarsa_box), ("td", td_box)])
def test_agents_follow_their_algorithm_box(method, box):
    inst = random_instance(5, views=9)
    episodes, h = 25, 6
    config = Config(episodes=episodes, hidden=h, trace_decay=MU, learning_rate=ALPHA, epsilon=EPS,
                    explore_episodes=episodes, seed=3)
    agent = planning.make_agent(inst, method, 1.0, config)
    agent.net.theta += np.random.default_rng(0).normal(0, 0.5, agent.net.theta.shape)  # not near zero
    theta0 = agent.net.theta.copy()
    agent.train(episodes)
    out = box(ViewPlanningEnv(inst, 1.0), theta0, h, episodes, 3)
    theta = out[0] if isinstance(out, tuple) else out
    assert not np.allclose(theta, theta0)  # it learned something
    assert np.allclose(agent.net.theta, theta, rtol=1e-9, atol=1e-12)
    if method == "watkins-q":
        assert out[1] > 3  # exploration happened, so the trace was cut


def test_td_reads_the_state_alone():
    inst = random_instance(5, views=9)
    td = planning.make_agent(inst, "td", 1.0, Config(hidden=4))
    q = planning.make_agent(inst, "sarsa", 1.0, Config(hidden=4))
    assert td.net.n_inputs == inst.n_views and q.net.n_inputs == inst.n_views + 2
    assert td.x((0, 3)).tolist() == [0, 3] and q.x((0, 3), 1).tolist() == [0, 3, inst.n_views + 1]


def best_sequence(env, s):
    """(views still to add, λ sequence) of the best λ sequence from state s: exhaustive search."""
    if env.terminal(s):
        return 0, ()
    options = []
    for a in range(len(env.lambdas)):
        t, _ = env.step(s, a)
        n, seq = best_sequence(env, t)
        options.append((n + 1, (a, *seq)))
    return min(options)


def test_training_finds_a_lambda_sequence_no_greedy_start_finds():
    """Random instance 44 (12 views, found by enumerating every λ sequence from every start): the
    best sequence has 3 views, greedy from every start needs 4. Under the paper's protocol (the
    policy alone, from the start of highest value) the untrained agents plan 4 and the trained
    ones 3; a broken update (a flipped sign, a dropped trace cut) does not get there."""
    inst = random_instance(44, views=12)
    env = ViewPlanningEnv(inst, 1.0)
    best = min(1 + best_sequence(env, (int(c),))[0] for c in env.starts)
    assert best == 3
    assert planners.heuristic(inst, "multistart-greedy", 1.0).n_views == 4
    assert planners.heuristic(inst, "greedy", 1.0).n_views == 4
    for method in ("td", "sarsa", "watkins-q"):
        untrained = planning.plan_with_agent(inst, method, 1.0, episodes=0, seed=0, protocol="paper")
        trained = planning.plan_with_agent(inst, method, 1.0, episodes=1500, seed=0, protocol="paper")
        assert untrained.n_views == 4, method
        assert trained.n_views == 3 and trained.source == "policy", method
        assert planners.meets(planners.coverage_of(inst, trained.views), 1.0)
