"""Value network gradients, agents on instances with known answers, the never-worse guarantee."""

import copy

import numpy as np
import pytest

from viewplan import methods, planners
from viewplan.errors import ModelFileError
from viewplan.rl import planning
from viewplan.rl.agent import Config
from viewplan.rl.mlp import MLP

from .helpers import random_instance


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_analytic_gradient_matches_finite_differences(seed):
    rng = np.random.default_rng(seed)
    net = MLP(n_inputs=12, hidden=7, seed=seed)
    net.theta += rng.normal(0, 0.3, net.theta.shape)
    active = np.sort(rng.choice(12, size=4, replace=False))
    grad = net.gradient(active)
    numeric = np.zeros_like(grad)
    eps = 1e-6
    for k in range(len(net.theta)):
        old = net.theta[k]
        net.theta[k] = old + eps
        up = net.value(active)
        net.theta[k] = old - eps
        down = net.value(active)
        net.theta[k] = old
        numeric[k] = (up - down) / (2 * eps)
    assert np.linalg.norm(grad - numeric) / np.linalg.norm(numeric) < 1e-6


def test_sparse_input_equals_dense_forward():
    net = MLP(n_inputs=9, hidden=5, seed=3)
    active = np.array([1, 4, 8])
    x = np.zeros(9)
    x[active] = 1
    sigma = 1 / (1 + np.exp(-(net.W @ x + net.b_hidden)))
    assert net.value(active) == pytest.approx(net.theta[-1] + net.w @ sigma)


@pytest.mark.parametrize("method", ["sarsa", "watkins-q", "td"])
def test_seeded_runs_repeat_exactly(method):
    inst = random_instance(2, views=14)
    a = planning.train(inst, method, 1.0, episodes=40, seed=5)[0]
    b = planning.train(inst, method, 1.0, episodes=40, seed=5)[0]
    assert np.array_equal(a.net.theta, b.net.theta) and a.history == b.history
    c = planning.train(inst, method, 1.0, episodes=40, seed=6)[0]
    assert not np.array_equal(a.net.theta, c.net.theta)


@pytest.mark.parametrize("method", ["sarsa", "watkins-q", "td"])
def test_traces_reset_every_episode(method):
    inst = random_instance(4, views=14)
    agent = planning.train(inst, method, 1.0, episodes=3, seed=0)[0]
    # a fresh agent with the same weights and random state must do exactly the same next episode
    fresh = planning.make_agent(inst, method, 1.0, copy.deepcopy(agent.config))
    fresh.net.theta[:] = agent.net.theta
    fresh.rng = copy.deepcopy(agent.rng)
    fresh.episodes_done = agent.episodes_done
    agent.episode()
    fresh.episode()
    assert np.array_equal(agent.net.theta, fresh.net.theta)


def test_the_product_plan_is_a_complete_cover_and_says_where_it_came_from():
    inst = random_instance(3, views=16)
    for method in ("sarsa", "watkins-q", "td"):
        p = methods.plan(inst, method, 1.0, episodes=10, seed=0)
        assert planners.meets(planners.coverage_of(inst, p.views), 1.0)
        assert p.source in ("policy", "best-episode", "greedy") and p.params["protocol"] == "product"


def test_model_round_trip_and_mismatch(tmp_path):
    inst = random_instance(1, views=12)
    path = tmp_path / "m.npz"
    planning.train_and_save(inst, "td", 1.0, path, episodes=20, seed=0)
    agent = planning.make_agent(inst, "td", 1.0, Config(episodes=0), model=path)
    saved = planning.train(inst, "td", 1.0, episodes=20, seed=0)[0]
    assert np.array_equal(agent.net.theta, saved.net.theta)
    with pytest.raises(ModelFileError, match="sarsa"):
        planning.make_agent(inst, "sarsa", 1.0, Config(), model=path)
    with pytest.raises(ModelFileError, match="another instance"):
        planning.make_agent(random_instance(2, views=12), "td", 1.0, Config(), model=path)
    (tmp_path / "bad.npz").write_bytes(b"not a model")
    with pytest.raises(ModelFileError):
        planning.make_agent(inst, "td", 1.0, Config(), model=tmp_path / "bad.npz")


def test_memoised_transitions_hit_the_cache():
    inst = random_instance(0, views=12)
    p = methods.plan(inst, "td", 1.0, episodes=60, seed=0)
    assert 0.5 < p.params["nbv_cache_hit_rate"] <= 1.0


def test_a_shared_memo_changes_nothing_but_speed():
    """Transitions are memoised once per instance for every agent and RCC. What SARSA left there
    at RCC 1.0 must not change TD's training at 0.7 (terminal states differ between the two)."""
    def td(inst):
        return planning.train(inst, "td", 0.7, episodes=40, seed=3)[0]

    alone = td(random_instance(5, views=12))
    shared = random_instance(5, views=12)
    planning.train(shared, "sarsa", 1.0, episodes=40, seed=1)
    after = td(shared)
    assert after.env.memo is planning.make_agent(shared, "sarsa", 0.5, Config()).env.memo
    assert planners.heuristic(shared, "greedy", 1.0).n_views > planners.heuristic(shared, "greedy", 0.7).n_views
    assert after.history == alone.history
    assert np.array_equal(after.net.theta, alone.net.theta)
    assert after.env.misses < alone.env.misses


def test_a_memo_that_forgets_at_its_budget_trains_the_same():
    """Past its memory budget the memo drops every transition; they are recomputed, from a snapshot
    or from empty, and training must not notice."""
    from viewplan.rl.env import Transitions

    def td(memo=None):
        inst = random_instance(6, views=12)
        agent = planning.make_agent(inst, "td", 1.0, Config(episodes=60, seed=2), memo=memo and memo(inst))
        agent.train(60)
        return agent

    alone = td()
    forgetful = td(lambda inst: Transitions(inst, (0.0, 1.0), snapshot_bytes=1, state_bytes=3000))
    assert forgetful.env.memo.forgotten > 5 and alone.env.memo.forgotten == 0
    assert forgetful.history == alone.history
    assert np.array_equal(forgetful.net.theta, alone.net.theta)


def test_plots_are_written(tmp_path):
    import viewplan
    from viewplan import mesh as vm

    viewplan.run(viewplan.JobSpec(mesh=vm.builtin("box"), cameras="sphere:8", width=32, height=24, method="sarsa",
                                  episodes=20, plots=str(tmp_path), jobs=1, cache_dir=str(tmp_path)))
    assert (tmp_path / "sarsa_learning_curve.png").stat().st_size > 1000
    assert (tmp_path / "sarsa_returns.png").stat().st_size > 1000


def test_sparse_trace_equals_the_dense_trace():
    rng = np.random.default_rng(0)
    net = MLP(n_inputs=20, hidden=6, seed=0)
    e, dense = net.trace(), np.zeros_like(net.theta)
    theta0 = net.theta.copy()
    for _ in range(30):
        active = np.sort(rng.choice(20, size=rng.integers(1, 5), replace=False))
        assert e.add_gradient(active) == pytest.approx(net.add_gradient(active, dense))
        op = rng.integers(3)
        if op == 0:
            e.decay(0.5)
            dense *= 0.5
        elif op == 1:
            step = rng.normal() * 0.01
            before = net.theta.copy()
            e.apply(step)
            assert np.allclose(net.theta, before + step * dense)
        else:
            e.reset()
            dense[:] = 0
        assert np.allclose(e.dense(), dense)
    assert not np.array_equal(net.theta, theta0)


@pytest.mark.parametrize("method, explores", [("watkins-q", 10), ("sarsa", 0)])
def test_each_agent_explores_by_its_default_schedule(method, explores):
    """Section 5: Watkins-Q explores (ε-greedy) in the first half of its episodes, SARSA never (TD
    takes the best successor, Alg. 3, and has no ε): an exploring step draws a random number, so
    the random state after each episode tells."""
    inst = random_instance(3, views=14)

    def states(explore_episodes):
        agent = planning.make_agent(inst, method, 1.0, Config(episodes=20, seed=1, explore_episodes=explore_episodes))
        out = []
        agent.train(20, callback=lambda a: out.append(a.rng.bit_generator.state["state"]["state"]))
        return out

    default = states(None)
    assert default == states(explores)
    assert default != states(explores + 1)


@pytest.mark.parametrize("method", ["sarsa", "watkins-q", "td"])
def test_each_agent_explores_on_its_default_schedule(method, monkeypatch):
    # the paper: Watkins-Q explores in the first half of its episodes; SARSA and TD follow their values
    inst = random_instance(3, views=12)
    explored_in = []
    original = planning.AGENT_CLASSES[method].epsilon_greedy

    def recording(agent, s):
        a, explored = original(agent, s)
        explored_in.append((agent.episodes_done, explored))
        return a, explored

    monkeypatch.setattr(planning.AGENT_CLASSES[method], "epsilon_greedy", recording)
    agent, _ = planning.train(inst, method, 1.0, episodes=16, config=Config(epsilon=1.0, seed=4))
    assert agent.config.explore_episodes is None and agent.episodes_done == 16
    explored = sorted({k for k, e in explored_in if e})
    if method == "watkins-q":
        assert explored == list(range(8))  # with ε = 1 every choice of the first 8 episodes is random
        assert all(not e for k, e in explored_in if k >= 8)
    else:
        assert explored == [] and not agent.exploring()
