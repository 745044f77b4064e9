"""report.html in a real headless browser (the system's Chromium driven by Playwright): the demo's page
loads without console errors, draws the map, every loop-closure verification, the timeline, and links a
timeline point to the map. Skips, saying why, only where no browser (or no Playwright) exists."""
from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest

from rsm_graph.cli import main as cli

CHROMIUM = next((p for p in (os.environ.get("RSM_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                             shutil.which("chromium-browser")) if p and Path(p).exists()), None)
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """`rsm-graph demo` on the shipped demo log (without its L2 baseline run): loops closed and rejected."""
    out = tmp_path_factory.mktemp("demo") / "out"
    assert cli(["demo", "--out", str(out), "--no-baseline", "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def browser():
    if CHROMIUM is None:
        pytest.skip("no Chromium found (/usr/bin/chromium; `make test` installs it with apt-get where it can)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed "
                                                                 "(pip install -e '.[browser]')")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        yield b
        b.close()


@pytest.mark.slow
def test_report_html_is_self_contained(demo_run):
    page = (demo_run / "report.html").read_text(encoding="utf-8")
    # nothing is fetched: no remote URL in a src/href, no external script or stylesheet
    for needle in ('src="http', "src='http", 'href="http', "<link rel=\"stylesheet\"", "<script src"):
        assert needle not in page, needle
    assert "data:image/png;base64," in page


@pytest.mark.slow
def test_demo_report_in_a_headless_browser(demo_run, browser, tmp_path):
    report = json.loads((demo_run / "report.json").read_text())
    attempts = report["loop_closures"]["attempts"]
    kept = report["loop_closures"]["kept"]
    assert kept >= 1 and any(a["code"] != "accepted" for a in attempts), "the slice must close and reject loops"
    ctx = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = ctx.new_page()
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    requests = []
    page.on("request", lambda r: requests.append(r.url) if not r.url.startswith(("file:", "data:")) else None)
    page.goto((demo_run / "report.html").resolve().as_uri())
    page.wait_for_selector("#loops line.loop")
    assert errors == [] and requests == []
    assert page.locator("#map image.gridmap").count() == 1
    assert page.locator("#map polyline.traj").count() == 1
    assert page.locator("#keyframes circle").count() == report["keyframes"]
    assert page.locator("#loops line.loop").count() == len(attempts)
    assert page.locator("#loops line.kept").count() == kept
    assert page.locator("#loops line.rejected").count() == sum(a["code"] != "accepted" for a in attempts)
    # every keyframe after the first was matched: one point each on the timeline
    assert page.locator("#timeline-ratio circle").count() == report["keyframes"] - 1
    assert page.locator("#ellipses ellipse").count() > 0

    # hover the middle of a rejected loop closure's mark: the verification under the pointer (this one, or
    # one drawn over it) is highlighted and the tooltip gives its inlier ratio, χ² and reason
    n = next(n for n, a in enumerate(attempts) if a["code"] != "accepted")
    page.locator("#loop-hits line").nth(n).hover(force=True)
    (hot,) = page.locator("#loops line.hot").all()
    shown = attempts[int(hot.get_attribute("data-n"))]
    tip = page.locator("#tooltip")
    assert tip.is_visible()
    text = tip.inner_text()
    j, i = shown["keyframes"]
    status = hot.get_attribute("data-status")
    assert f"loop closure {j} -> {i}: {status}" in text
    if status == "rejected":
        assert f"({shown['code']})" in text
    ratio = f"{shown['inlier_ratio']:.3f}" if shown["inlier_ratio"] is not None else "n/a"
    assert f"inlier ratio {ratio}" in text and "gate chi2" in text

    # click a timeline point: the keyframe is highlighted on the map, at that keyframe's mark
    # (a point not covered by a neighbour, so that the click lands on it)
    k = page.evaluate("""() => [...document.querySelectorAll('#timeline-ratio circle')].map(c => {
        const r = c.getBoundingClientRect();
        return document.elementFromPoint(r.x + r.width / 2, r.y + r.height / 2) === c ? c.dataset.k : null;
    }).filter(k => k !== null)[5]""")
    point = page.locator(f"#timeline-ratio circle[data-k='{k}']")
    point.click()
    hl = page.locator("#highlight")
    assert hl.get_attribute("visibility") == "visible" and hl.get_attribute("data-k") == k
    mark = page.locator(f"#keyframes circle[data-k='{k}']")
    assert float(hl.get_attribute("cx")) == pytest.approx(float(mark.get_attribute("cx")))
    assert float(hl.get_attribute("cy")) == pytest.approx(float(mark.get_attribute("cy")))
    assert f"keyframe {k} at" in page.locator("#selected").inner_text()
    assert "sel" in point.get_attribute("class")
    page.screenshot(path=str(tmp_path / "report.png"), full_page=True)
    assert (tmp_path / "report.png").stat().st_size > 10_000
    assert errors == []
    ctx.close()
