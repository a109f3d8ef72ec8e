"""The 3D viewer: its page opened from file:// in headless Chromium (Debian's, driven by Playwright)
with the network off, its data against the plan, its server on 127.0.0.1, and its lint."""

import io
import json
import shutil
import subprocess
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from viewplan import JobSpec, pipeline, viewer
from viewplan import mesh as vm
from viewplan.errors import InvalidInputError

ROOT = Path(__file__).resolve().parents[1]
ARTEFACTS = ROOT / "build" / "test-artefacts"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    spec = JobSpec(mesh=vm.builtin("two-boxes"), cameras="sphere:40", width=96, height=72, jobs=1,
                   cache_dir=str(tmp / "cache"), tour=True, tour_start=(0.0, -6.0, 0.0))
    result = pipeline.run(spec)
    plan = result.to_dict()
    return result.visibility, plan, viewer.write(result.visibility, plan, tmp / "plan.html")


def image(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=np.int16)


def test_the_page_in_a_browser_offline(planned):
    from playwright.sync_api import sync_playwright

    vis, plan, page_path = planned
    requests, errors = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, timeout=30_000)
        try:
            context = browser.new_context(offline=True, viewport={"width": 900, "height": 560})
            context.on("request", lambda r: requests.append(r.url))
            page = context.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.goto(page_path.as_uri(), timeout=30_000)
            page.wait_for_selector("body[data-ready='1']", timeout=30_000)
            canvas = page.locator("#view")
            drawn = image(canvas.screenshot())
            assert (np.abs(drawn - 255).sum(axis=2) > 30).mean() > 0.01  # the mesh, not the white background
            assert page.inner_text("#figure-faces") == str(vis.mesh.n_faces)
            assert page.inner_text("#figure-views") == str(plan["n_views"])
            assert page.locator(".label").count() == plan["n_views"]
            view = plan["views"][1]
            page.click(f"#view-list button[data-view='{view}']")
            assert page.evaluate("window.viewplanViewer.state.highlighted") == view
            assert page.get_attribute(f".label[data-view='{view}']", "class") == "label on"
            assert np.abs(image(canvas.screenshot()) - drawn).sum() > 0  # its frustum and faces lit
            page.eval_on_selector("#replay", "e => { e.value = 1; e.dispatchEvent(new Event('input')); }")
            first = float(page.get_attribute("#replay-coverage", "data-value"))
            page.eval_on_selector("#replay", "e => { e.value = e.max; e.dispatchEvent(new Event('input')); }")
            assert page.get_attribute("#replay-coverage", "data-value") == "1"
            assert page.inner_text("#replay-coverage") == "100.0%" and 0 < first < 1
            ARTEFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTEFACTS / "viewer.png"))
        finally:
            browser.close()
    assert not errors
    assert all(url.startswith("file:") for url in requests)


def test_the_page_holds_the_plan_s_data(planned):
    vis, plan, page_path = planned
    text = page_path.read_text()
    start = text.index('id="viewplan-data">') + len('id="viewplan-data">')
    data = json.loads(text[start:text.index("</script>", start)])
    assert data["views"] == plan["views"] and data["tour"]["legs"] and len(data["view_poses"]) == plan["n_views"]
    offsets = np.frombuffer(__import__("base64").b64decode(data["view_offsets"]), "<u4")
    seen = vis.seen()
    assert list(np.diff(offsets)) == [seen.indptr[v + 1] - seen.indptr[v] for v in plan["views"]]


def test_the_page_is_served_from_loopback_only(planned):
    _, _, page_path = planned
    server, url = viewer.serve(page_path)
    try:
        assert server.server_address[0] == "127.0.0.1" and url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=5) as r:
            assert r.read() == page_path.read_bytes()
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(url.rsplit("/", 1)[0] + "/etc/passwd", timeout=5)
    finally:
        server.shutdown()
        server.server_close()


def test_a_plan_without_its_matrix_is_a_clear_error(planned, tmp_path):
    vis, plan, _ = planned
    with pytest.raises(InvalidInputError, match="not in the cache") as err:
        viewer.visibility_of(plan, cache_dir=tmp_path)
    assert err.value.field == "visibility"
    other = pipeline.run(JobSpec(mesh=vm.builtin("box"), cameras="sphere:4", width=32, height=24, jobs=1,
                                 cache_dir=str(tmp_path), visibility_only=True)).visibility
    from viewplan import visibility as vv

    vv.save(other, tmp_path / "other.npz")
    with pytest.raises(InvalidInputError, match="another mesh"):
        viewer.visibility_of(plan, tmp_path / "other.npz")


def test_the_viewer_source_passes_its_lint():
    out = subprocess.run(["npm", "run", "--silent", "lint"], cwd=ROOT / "viewer", capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
