"""``viewplan batch``: one job spec over many meshes and a grid of RCCs, methods and seeds.

Each job writes ``OUT/jobs/KEY.json`` (the plan, or ``{"error": ...}``); a re-run skips the jobs
whose plans exist, so a batch is resumable. ``OUT/summary.csv`` and ``summary.md`` list every job.
Jobs run one after another here, or as tasks of an executor (``viewplan_ray.RayExecutor``: a Ray
cluster) whose ``map(fn, args_list)`` yields ``(index, fn(*args))`` as tasks finish.
"""

from __future__ import annotations

import csv
import itertools
import json
from importlib.metadata import entry_points
from pathlib import Path

from . import mesh as vm
from .errors import InvalidInputError, ViewplanError
from .spec import JobSpec

SUMMARY_FIELDS = ("key", "mesh", "method", "rcc", "seed", "n_views", "coverage", "seconds", "error")


def expand(source, base: JobSpec, rccs=(), methods=(), seeds=()) -> list[tuple[str, JobSpec]]:
    """(key, spec) of every job: each mesh of ``source`` (a mesh file, a folder, or a JSON spec
    whose ``mesh`` is one of those) crossed with the grid (empty: the spec's own value)."""
    source = Path(source)
    if source.suffix.lower() == ".json":
        try:
            doc = json.loads(source.read_text())
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"cannot read a job spec from {source.name}: {exc.__class__.__name__}",
                                    "spec") from None
        base = JobSpec.from_dict({**base.to_dict(), **doc})
        source = (source.parent / str(base.mesh)) if base.mesh else source.parent
    if source.is_dir():
        meshes = sorted(f for f in source.iterdir() if f.suffix.lower() in vm.SUPPORTED_SUFFIXES)
    elif source.is_file():
        meshes = [source]
    else:
        raise InvalidInputError(f"no such mesh file or folder: {source.name}", "mesh")
    if not meshes:
        raise InvalidInputError(f"{source.name} holds no mesh files", "mesh")
    out = []
    for m, rcc, method, seed in itertools.product(meshes, rccs or [base.rcc], methods or [base.method],
                                                  seeds or [base.seed]):
        spec = base.replace(mesh=str(m), rcc=rcc, method=method, seed=seed)
        out.append((f"{m.stem}__{method.replace(':', '-')}__rcc{rcc:g}__seed{seed}", spec))
    return out


def run_one(spec_dict: dict) -> dict:
    """One job, as a plain function of plain data (so any executor can ship it): the plan's dict,
    or ``{"error": message}`` for bad input (a job that fails does not stop the others)."""
    from .pipeline import run

    try:
        return run(JobSpec.from_dict(spec_dict)).to_dict()
    except ViewplanError as exc:
        return {"error": str(exc)}
    except Exception as exc:  # noqa: BLE001 -- one broken job is reported, the others go on
        return {"error": f"internal error ({type(exc).__name__})"}


def executor_for(address: str | None):
    """The executor of ``--ray ADDRESS|auto|local`` (the ``ray`` extra registers it), or None."""
    if address is None:
        return None
    found = [e for e in entry_points(group="viewplan.executors") if e.name == "ray"]
    if not found:
        raise InvalidInputError("needs the ray extra: pip install 'viewplan[ray]'", "ray")
    return found[0].load()(address)


class Sequential:
    """The executor of one process: tasks one after another."""

    def map(self, fn, args_list):
        for k, args in enumerate(args_list):
            yield k, fn(*args)


def run(source, out, base: JobSpec, rccs=(), methods=(), seeds=(), executor=None, log=print) -> list[dict]:
    """Run the batch; returns the summary rows (one per job)."""
    out = Path(out)
    (out / "jobs").mkdir(parents=True, exist_ok=True)
    jobs = expand(source, base, rccs, methods, seeds)
    todo = [(k, s) for k, s in jobs if not _done(out, k)]
    log(f"batch: {len(jobs)} jobs, {len(jobs) - len(todo)} already done, {len(todo)} to run")
    executor = executor or Sequential()
    for i, result in executor.map(run_one, [(s.to_dict(),) for _, s in todo]):
        key = todo[i][0]
        (out / "jobs" / f"{key}.json").write_text(json.dumps(result))
        log(f"{key}: {result.get('error') or str(result['n_views']) + ' views'}")
    rows = [_row(out, k, s) for k, s in jobs]
    _write_summary(out, rows)
    return rows


def _done(out: Path, key: str) -> bool:
    path = out / "jobs" / f"{key}.json"
    if not path.exists():
        return False
    try:
        return "error" not in json.loads(path.read_text())  # failed jobs run again
    except ValueError:
        return False


def _row(out: Path, key: str, spec: JobSpec) -> dict:
    d = json.loads((out / "jobs" / f"{key}.json").read_text())
    return {"key": key, "mesh": Path(str(spec.mesh)).name, "method": spec.method, "rcc": spec.rcc, "seed": spec.seed,
            "n_views": d.get("n_views"), "coverage": d.get("coverage"), "seconds": d.get("seconds"),
            "error": d.get("error", "")}


def _write_summary(out: Path, rows: list[dict]) -> None:
    with open(out / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, SUMMARY_FIELDS)
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(SUMMARY_FIELDS) + " |", "|---" * len(SUMMARY_FIELDS) + "|"]
    for r in rows:
        lines.append("| " + " | ".join("" if r[k] is None else str(r[k]) for k in SUMMARY_FIELDS) + " |")
    failed = sum(1 for r in rows if r["error"])
    (out / "summary.md").write_text(f"{len(rows)} jobs, {failed} failed\n\n" + "\n".join(lines) + "\n")
