"""``viewplan report``: the paper's Table 1 and Figures 5, 7 and 8 on any set of meshes."""

from __future__ import annotations

import csv
import json
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import mesh as vm
from .. import methods as vmethods
from .. import pipeline, registry, viewer
from ..errors import ViewplanError
from ..planners import greedy
from ..rl.plots import FIGURE6_AGENTS, value_scatter, value_summary, write_value_scatter
from . import pictures
from .settings import ReportSpec, split_method

LABELS = {"greedy": "Greedy", "alternating": "Alternating-λ", "sarsa": "SARSA", "watkins-q": "Watkins-Q",
          "td": "TD", "textbook-greedy": "Textbook greedy", "multistart-greedy": "Multi-start greedy",
          "exact": "Exact (best plan)", "sarsa:paper": "SARSA (paper's protocol)",
          "watkins-q:paper": "Watkins-Q (paper's protocol)", "td:paper": "TD (paper's protocol)"}
REPORT_AGENT_TIME_LIMIT = 1e7  # seconds: no limit in practice
#: The paper's first group of objects, planned at RCC 0.99 (the rest at 1.0), by the ``object``
#: column of a ``MANIFEST.tsv`` beside the meshes (``--paper-rcc``).
PAPER_RCC_099 = {"mountains", "yosemite_valley", "wind_turbine", "skull", "statue_of_liberty", "engine_block",
                 "knot", "plane"}


def paper_rcc(path: Path, default: float) -> float:
    """The paper's RCC for a mesh: 0.99 for its first group of objects, 1.0 for the rest; ``default``
    when no MANIFEST.tsv beside the mesh names it."""
    manifest = path.parent / "MANIFEST.tsv"
    if manifest.exists():
        rows = [line.split("\t") for line in manifest.read_text().splitlines()]
        header = rows[0]
        if "file" in header and "object" in header:
            i, j = header.index("file"), header.index("object")
            for row in rows[1:]:
                if len(row) > max(i, j) and row[i] == path.name:
                    return 0.99 if row[j] in PAPER_RCC_099 else 1.0
    return default


@dataclass
class MeshResult:
    name: str
    candidates: int = 0
    faces: int = 0
    views: dict = field(default_factory=dict)  # method -> n_views
    seconds: dict = field(default_factory=dict)  # method -> planning seconds
    ms_per_episode: dict = field(default_factory=dict)
    sources: dict = field(default_factory=dict)
    histories: dict = field(default_factory=dict)  # agent (sarsa, watkins-q, td) -> views per episode
    lower_bound: int | None = None
    lp_bound: float | None = None
    optimal: bool | None = None
    by_rcc: dict = field(default_factory=dict)  # rcc -> {method: n_views}
    rcc: float | None = None  # the RCC of the table's rows
    visibility: str = ""
    episodes: int | None = None  # per agent
    protocol: dict = field(default_factory=dict)  # method -> product | paper
    #: agent -> views of greedy NBV(0) from the start its paper-protocol plan chose: what learned λ
    #: adds over that start alone
    greedy_from_policy_start: dict = field(default_factory=dict)
    #: sarsa, td -> :func:`viewplan.rl.plots.value_summary` of its Figure 6
    fig6: dict = field(default_factory=dict)
    error: str = ""


def expand(inputs) -> list[Path]:
    """Mesh files from files and folders; a folder's meshes go smallest file first, so a long run
    has most meshes done early."""
    out = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            out += sorted((f for f in p.iterdir() if f.suffix.lower() in vm.SUPPORTED_SUFFIXES),
                          key=lambda f: (f.stat().st_size, f.name))
        else:
            out.append(p)
    return out


def run_mesh(path: Path, spec: ReportSpec, log) -> tuple[MeshResult, dict | None]:
    """All methods on one mesh; returns the numbers and what the pictures need."""
    res = MeshResult(path.stem)
    rcc = paper_rcc(path, spec.base.rcc) if spec.paper_rcc else spec.base.rcc
    base = spec.base.replace(mesh=path, visibility_only=True, rcc=rcc, episodes=spec.episodes(path.stem))
    res.rcc, res.visibility, res.episodes = rcc, base.visibility, base.episodes
    try:
        vis = pipeline.visibility(base, log.views(path.stem))
    except ViewplanError as exc:
        res.error = str(exc)
        return res, None
    mesh, cams = vis.mesh, vis.cameras
    res.candidates, res.faces = len(cams), mesh.n_faces
    plans, agents, trained = {}, {}, {}
    for method in spec.methods:
        log.status(f"{path.stem}: {method}")
        name, protocol = split_method(method)
        # agents train their whole episode budget here; --time-limit is the exact solver's
        limit = REPORT_AGENT_TIME_LIMIT if name in registry.AGENTS else base.time_limit
        row = base.replace(method=name, protocol=protocol, visibility_only=False, time_limit=limit)
        p, agent = _plan(row, vis, trained, log.episode(method) if name in registry.AGENTS else None)
        plans[method] = p
        res.views[method], res.seconds[method] = p.n_views, p.seconds
        if name in registry.AGENTS:
            if protocol == "paper" and p.params["policy_plan"]:
                start = p.params["policy_plan"][0]
                res.greedy_from_policy_start[name] = len(greedy.multistart(pipeline.instance_of(vis), rcc,
                                                                           [start])[0].chosen)
            res.protocol[method] = protocol
            res.ms_per_episode[method] = p.params["ms_per_episode"]
            res.sources[method] = p.source
            res.histories[name] = list(agent.history)  # one training serves both protocols
            agents[method] = agent
        if method == "exact":
            res.lower_bound, res.lp_bound, res.optimal = p.lower_bound, p.lp_bound, p.optimal
    for rcc in spec.fig8_rccs:
        row, trained = {}, {}
        for method in spec.methods:
            if rcc == res.rcc:
                row[method] = res.views[method]
                continue
            log.status(f"{path.stem}: {method} at RCC {rcc}")
            name, protocol = split_method(method)
            limit = REPORT_AGENT_TIME_LIMIT if name in registry.AGENTS else spec.fig8_time_limit
            job = base.replace(method=name, protocol=protocol, rcc=rcc, visibility_only=False,
                               episodes=spec.fig8_episodes, time_limit=limit)
            row[method] = _plan(job, vis, trained)[0].n_views
        res.by_rcc[rcc] = row
    best = min(plans.values(), key=lambda p: p.n_views)
    scatters = figure6(agents)
    res.fig6 = {name: value_summary(s) for name, s in scatters.items()}
    return res, {"mesh": mesh, "vis": vis, "cams": cams, "best": best, "greedy": plans.get("greedy"),
                 "scatters": scatters}


def figure6(agents: dict) -> dict:
    """Fig. 6's scatter of SARSA and TD, as the paper shows them (one training serves both
    protocols), or of the first agent trained when neither is: ``method -> agent`` in, ``name ->
    scatter`` out."""
    if not agents:
        return {}
    shown = {name: agents[m] for m in agents for name in FIGURE6_AGENTS if split_method(m)[0] == name}
    if not shown:
        first = next(iter(agents))
        shown = {split_method(first)[0]: agents[first]}
    return {name: value_scatter(agent) for name, agent in shown.items()}


def _plan(spec, vis, trained: dict, progress=None):
    """(plan, agent or None) of one report row. An agent already trained at this RCC under the
    other protocol (same seed and budget, so the same agent) is planned with again, not retrained;
    ``trained`` maps agent names to ``(agent, ms per episode)``."""
    if spec.method in trained:
        p = vmethods.plan(pipeline.instance_of(vis), spec.method, spec.rcc, time_limit=spec.time_limit,
                          prune_views=spec.prune, protocol=spec.protocol, trained=trained[spec.method])
        return p, trained[spec.method][0]
    run = pipeline.plan(spec, vis, progress)
    if spec.method in registry.AGENTS:
        trained[spec.method] = (run.agent, run.plan.params["ms_per_episode"])
    return run.plan, run.agent


def report_one(path: str, spec: ReportSpec, log=None) -> tuple[dict, dict[str, bytes]]:
    """One mesh of the report as a plain function an executor can ship (a Ray task): its record
    (the fields of :class:`MeshResult`) and its pictures, ``file name -> bytes``. ``log``: progress
    bars here (none in a task)."""
    import tempfile

    res, ctx = run_mesh(Path(path), spec, log or Quiet())
    files = {}
    if ctx is not None:
        with tempfile.TemporaryDirectory(prefix="vpreport-") as tmp:
            write_pictures(Path(tmp), res, ctx)
            files = {f.name: f.read_bytes() for f in sorted((Path(tmp) / "meshes").iterdir())}
    return dict(res.__dict__), files


def write_pictures(out: Path, res: MeshResult, ctx: dict) -> None:
    mesh, seen, cams, best = ctx["mesh"], ctx["vis"].seen(), ctx["cams"], ctx["best"]
    folder = out / "meshes"
    pictures.coverage_render(mesh, seen, cams, best.views, folder / f"{res.name}_coverage.png", size=(640, 480))
    if ctx["greedy"] is not None:
        pictures.multiplicity_render(mesh, seen, ctx["greedy"].views, folder / f"{res.name}_greedy_overlap.png",
                                     size=(640, 480))
    pictures.export_coverage_scene(mesh, seen, cams, best.views, folder / f"{res.name}_coverage.glb")
    try:
        viewer.write(ctx["vis"], best.to_dict(), folder / f"{res.name}_viewer.html")
    except ViewplanError:  # set up without the viewer (scripts/setup.sh --no-viewer): the pictures stand
        pass
    if ctx["scatters"]:
        write_value_scatter(ctx["scatters"], folder / f"{res.name}_fig6.png",
                            title=f"{res.name}: estimated against actual return")


def write_table(out: Path, results: list[MeshResult], methods) -> None:
    ok = [r for r in results if not r.error]
    rows = [("Candidate cameras", [r.candidates for r in ok])]
    for m in methods:
        rows.append((LABELS[m], [r.views.get(m) for r in ok]))
    if "exact" in methods:
        rows.append(("Proven lower bound", [r.lower_bound for r in ok]))
        rows.append(("Optimal", ["yes" if r.optimal else "no" for r in ok]))
    rows.insert(1, ("RCC", [r.rcc for r in ok]))
    agents = [m for m in methods if split_method(m)[0] in registry.AGENTS]
    for m in agents:
        rows.append((f"{LABELS[m]} ms/episode", [_fmt(r.ms_per_episode.get(m)) for r in ok]))
    for m in agents:
        rows.append((f"{LABELS[m]} plan source", [r.sources.get(m) for r in ok]))
    for m in agents:
        name, protocol = split_method(m)
        if protocol == "paper" and any(name in r.greedy_from_policy_start for r in ok):
            rows.append((f"Greedy from the start {LABELS[m]} chose",
                         [r.greedy_from_policy_start.get(name) for r in ok]))
    rows.append(("Planning time, greedy (s)", [_fmt(r.seconds.get("greedy"), 3) for r in ok]))
    names = [r.name for r in ok]
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row"] + names)
        for label, values in rows:
            w.writerow([label] + ["" if v is None else v for v in values])
    plan_rows = {LABELS[m] for m in methods}
    lines = ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for label, values in rows:
        cells = ["" if v is None else str(v) for v in values]
        if label in plan_rows:
            for k, r in enumerate(ok):
                if r.views.get(_method_of(label)) == min(r.views.values()):
                    cells[k] = f"**{cells[k]}**"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    failed = [r for r in results if r.error]
    if failed:
        lines += ["", "Skipped: " + "; ".join(f"{r.name} ({r.error})" for r in failed)]
    (out / "table.md").write_text("\n".join(lines) + "\n\nBold: fewest views on that mesh.\n")


def _method_of(label: str) -> str:
    return next(m for m, lab in LABELS.items() if lab == label)


def _fmt(x, digits=2):
    return None if x is None else round(float(x), digits)


def write_figures(out: Path, results: list[MeshResult], methods, fig8_budget: str = "") -> None:
    """Figures 7 and 8; ``fig8_budget`` says in Figure 8's caption what its re-planned RCCs ran with."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in results if not r.error]
    agents = list(dict.fromkeys(split_method(m)[0] for m in methods if split_method(m)[0] in registry.AGENTS))
    fig, ax = plt.subplots(figsize=(7, 4))
    for m in agents:
        curves = [np.asarray(r.histories[m], float) for r in ok if r.histories.get(m)]
        if not curves:
            continue
        n = min(len(c) for c in curves)
        mean = np.mean([c[:n] for c in curves], axis=0)
        w = max(1, n // 50)
        ax.plot(np.arange(w - 1, n), np.convolve(mean, np.ones(w) / w, mode="valid"), label=LABELS[m])
    greedy = [r.views["greedy"] for r in ok if "greedy" in r.views]
    if greedy:
        ax.axhline(np.mean(greedy), color="k", ls="--", lw=1, label="Greedy")
    ax.set(xlabel="training episode", ylabel="views (mean over meshes, moving average)",
           title="Figure 7: convergence")
    if ax.lines:
        ax.legend()
    fig.savefig(out / "fig7_convergence.png", dpi=130, bbox_inches="tight")
    plt.close(fig)

    rccs = sorted({rcc for r in ok for rcc in r.by_rcc}, reverse=True)
    if rccs:
        write_fig8(out, ok, methods, rccs, fig8_budget)


#: Figure 8's colours (Okabe-Ito, colour-blind-safe) and lines: baselines dashed, exact dotted.
FIG8_STYLE = {"greedy": ("#000000", "--"), "alternating": ("#e69f00", "--"), "textbook-greedy": ("#999999", "--"),
              "multistart-greedy": ("#56b4e9", "--"), "exact": ("#009e73", ":"), "sarsa": ("#d55e00", "-"),
              "watkins-q": ("#0072b2", "-"), "td": ("#cc79a7", "-")}


def write_fig8(out: Path, ok: list, methods, rccs, budget: str) -> None:
    """Figure 8: total views against the RCC over the meshes re-planned at every RCC, one panel per
    protocol of the agents (baselines in both), with the difference from greedy below: the
    direction of each gap is what the figure is for."""
    import matplotlib.pyplot as plt

    rows = [r for r in ok if all(rcc in r.by_rcc for rcc in rccs)]
    x = [float(rcc) for rcc in rccs]
    total = {m: np.array([sum(r.by_rcc[rcc][m] for r in rows) for rcc in rccs], float)
             for m in methods if all(m in r.by_rcc[rcc] for r in rows for rcc in rccs)}
    if "greedy" not in total:
        return
    baselines = [m for m in total if split_method(m)[0] not in registry.AGENTS]
    panels = [("paper", "the paper's protocol (policy alone)"), ("product", "our protocol")]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True, sharey="row", height_ratios=(3, 2))
    for col, (protocol, title) in enumerate(panels):
        shown = baselines + [m for m in total if split_method(m)[0] in registry.AGENTS
                             and (split_method(m)[1] == "paper") == (protocol == "paper")]
        for m in shown:
            colour, line = FIG8_STYLE.get(split_method(m)[0], ("#444444", "-"))
            label = LABELS[m].replace(" (paper's protocol)", "")
            axes[0, col].plot(x, total[m], line, color=colour, marker="o", ms=4, label=label)
            axes[1, col].plot(x, total[m] - total["greedy"], line, color=colour, marker="o", ms=4)
        axes[0, col].set_title(f"agents under {title}")
        axes[1, col].axhline(0, color="#000000", lw=0.8)
        axes[1, col].set_xlabel("RCC")
        axes[0, col].legend(fontsize=8, ncol=2)
    axes[0, 0].invert_xaxis()
    axes[1, 0].set_xticks(x)
    axes[0, 0].set_ylabel(f"views, total over {len(rows)} meshes")
    axes[1, 0].set_ylabel("views minus greedy's\n(below 0: fewer than greedy)")
    fig.suptitle("Figure 8: views against the RCC", fontsize=12)
    at_table = sum(1 for r in rows if float(r.rcc) == x[0])
    fig.text(0.5, -0.03, f"{len(rows)} meshes. At RCC {rccs[0]} the {at_table} that Table 1 plans there carry its "
             "plans (its episodes, its exact solver's time limit); every other point was re-planned with "
             f"{budget or 'the report options fig8_episodes and fig8_time_limit'}.", ha="center", fontsize=8,
             wrap=True)
    fig.tight_layout()
    fig.savefig(out / "fig8_views_vs_rcc.png", dpi=130, bbox_inches="tight")
    plt.close(fig)


class Quiet:
    """The log of a mesh reported elsewhere (a Ray task): no bars."""

    def status(self, text: str) -> None:
        pass

    def views(self, name):
        return None

    def episode(self, method):
        return None


class Log:
    """Progress on stderr: one bar over meshes, one over the current step."""

    def __init__(self, total: int):
        from tqdm import tqdm

        self._tqdm = tqdm
        self.bar = tqdm(total=total, desc="meshes", unit="mesh", file=sys.stderr, position=0)
        self.step = None

    def status(self, text: str) -> None:
        self.bar.set_postfix_str(text)

    def _inner(self, desc, total, unit):
        if self.step is not None:
            self.step.close()
        self.step = self._tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, position=1, leave=False)
        return self.step

    def views(self, name):
        def update(event):
            if event["done"] == 0:
                self._inner(f"{name}: rendering", event["total"], "view")
            self.step.update(event["done"] - self.step.n)
        return update

    def episode(self, method):
        bar = None

        def update(event):
            nonlocal bar
            if bar is None:
                bar = self._inner(method, event["total"], "ep")
            if event.get("episode"):
                bar.update(event["episode"] - bar.n)
                bar.set_postfix(views=event["current_views"], best=event["best_views"], refresh=False)
        return update

    def close(self):
        if self.step is not None:
            self.step.close()
        self.bar.close()


def run(spec: ReportSpec, inputs, out, resume: bool = False, ray: str | None = None) -> int:
    """The report of ``spec`` on the meshes of ``inputs`` (files and folders) into folder ``out``;
    ``resume`` keeps the meshes already in ``out/results.json``; ``ray``: each mesh a task on that
    cluster (``host:port``, ``auto`` or ``local``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = expand(inputs)
    start = time.perf_counter()
    results = []
    if resume and (out / "results.json").exists():  # keep the meshes already done
        kept = {r.name: r for r in load_results(out / "results.json") if not r.error}
        results = [(k, kept[path.stem]) for k, path in enumerate(paths) if path.stem in kept]
        print(f"report: {len(results)} of {len(paths)} meshes already in {out / 'results.json'}", file=sys.stderr)
    todo = [k for k in range(len(paths)) if k not in {i for i, _ in results}]
    log = Log(len(todo))
    if ray:  # each mesh a task; its pictures come back as bytes
        from ..batch import executor_for

        tasks = executor_for(ray).map(report_one, [(str(paths[k]), spec) for k in todo])
    else:
        tasks = ((i, report_one(str(paths[k]), spec, log)) for i, k in enumerate(todo))
    for i, (record, files) in tasks:
        k = todo[i]
        res = MeshResult(**record)
        for name, data in files.items():
            (out / "meshes").mkdir(exist_ok=True)
            (out / "meshes" / name).write_bytes(data)
        if res.error:
            print(f"viewplan report: skipped {paths[k].name}: {res.error}", file=sys.stderr)
        results.append((k, res))
        results.sort(key=lambda item: item[0])  # the inputs' order, whichever task finished first
        # rewritten after every mesh, so an interrupted run still leaves a usable report
        done = [r for _, r in results]
        write_results(out, done)
        write_table(out, done, spec.methods)
        write_figures(out, done, spec.methods, fig8_budget(spec))
        log.bar.update(1)
    log.close()
    results = [r for _, r in results]
    meta = {"command": " ".join(["viewplan", *sys.argv[1:]]), "seconds": time.perf_counter() - start,
            "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}",
            "episodes": spec.base.episodes, "rcc": spec.base.rcc, "cameras": spec.base.cameras,
            "resolution": f"{spec.base.width}x{spec.base.height}", "time_limit": spec.base.time_limit}
    (out / "run.json").write_text(json.dumps(meta, indent=1))
    print(f"report: {len(results)} meshes ({sum(1 for r in results if r.error)} skipped) in {meta['seconds']:.0f} s "
          f"-> {out}/table.md")
    return 0


def fig8_budget(spec: ReportSpec) -> str:
    return f"{spec.fig8_episodes} episodes per agent and {spec.fig8_time_limit:g} s for the exact solver"


def merge(from_results, out, methods, budget: str = "") -> int:
    """Rebuild table and figures in folder ``out`` from saved ``results.json`` files (e.g. of runs
    split across cores), with the table rows ``methods``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results, seen = [], set()
    for path in from_results:
        for r in load_results(path):
            if r.name not in seen:
                seen.add(r.name)
                results.append(r)
    write_results(out, results)
    write_table(out, results, methods)
    write_figures(out, results, methods, budget)
    print(f"report: merged {len(results)} meshes from {len(from_results)} files -> {out}/table.md")
    return 0


def write_results(out: Path, results: list[MeshResult]) -> None:
    """``results.json``, compact: the training curves hold up to 100K numbers per agent."""
    (out / "results.json").write_text(json.dumps([_public(r) for r in results], separators=(",", ":")))


def load_results(path) -> list[MeshResult]:
    """The records of a saved ``results.json`` (the inverse of :func:`_public`)."""
    out = []
    for d in json.loads(Path(path).read_text()):
        d["by_rcc"] = {float(k): v for k, v in d["by_rcc"].items()}
        out.append(MeshResult(**d))
    return out


def _public(r: MeshResult) -> dict:
    d = dict(r.__dict__)
    d["by_rcc"] = {str(k): v for k, v in r.by_rcc.items()}
    return d
