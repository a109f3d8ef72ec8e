"""scripts/check_claims.py: the committed docs state what results.json holds, and a number changed by
one in them is caught."""

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("check_claims", ROOT / "scripts" / "check_claims.py")
check_claims = importlib.util.module_from_spec(spec)
spec.loader.exec_module(check_claims)


def test_the_committed_docs_state_what_the_results_hold():
    assert check_claims.main(["--root", str(ROOT)]) == 0


@pytest.mark.parametrize("doc, before, after", [
    ("results/README.md", "| 447 | 456 | 423 / 440 / 422 |", "| 447 | 457 | 423 / 440 / 422 |"),
    ("results/README.md", "on 10 / 7 / 11 of 23 meshes", "on 10 / 7 / 12 of 23 meshes"),
    ("results/README.md", "TD by 10.0% per mesh", "TD by 10.1% per mesh"),
    ("results/README.md", "| 9 | 7 (+22%) | 7 (+22%) | 7 | 6 / 6 |", "| 9 | 7 (+22%) | 7 (+22%) | 7 | 6 / 5 |"),
    ("results/README.md", "At RCC 0.98 greedy totals 130 views", "At RCC 0.98 greedy totals 129 views"),
    ("benchmarks.md", "and 100K on duck", "and 101K on duck"),
    ("results/README.md", "totals 261 / 264 / 271 views", "totals 261 / 265 / 271 views"),  # the ablation
    ("results/README.md", "on 13 of 21 meshes for SARSA", "on 14 of 21 meshes for SARSA"),  # Figure 6
])
def test_a_number_changed_by_one_is_caught(tmp_path, doc, before, after):
    for name in ("results/README.md", "results/results.json", "benchmarks.md"):
        (tmp_path / "docs" / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / "docs" / name, tmp_path / "docs" / name)
    text = (tmp_path / "docs" / doc).read_text()
    assert before in text
    (tmp_path / "docs" / doc).write_text(text.replace(before, after, 1))
    assert check_claims.main(["--root", str(tmp_path)]) == 1
