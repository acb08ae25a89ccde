"""The report in a real headless Chromium, from file:// with no network: the verdict matrix
and a clip page load with every link, image, video, script and mesh resolving and a clean
console, and the 3D player advances frames when played. Screenshots are kept under
outputs/report-screenshots/ of the repository for a human to look at.

The pipeline is small but real: the seed's arm-wave keyframes on Qinglong, simulated in
MuJoCo and previewed (rendered kinematically), and a truncated BVH whose ingest fails (its
row must show the failure)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from browser import CHROMIUM, broken_links, open_page  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
WAVE = REPO / "datasets/keyframes/arm_wave_qinglong.yaml"
SHOTS = REPO / "outputs" / "report-screenshots"
PIPELINE = f"""
datasets:
  clips: {{path: clips}}
stages:
  ingest: {{uses: ingest, input: clips}}
  retarget: {{uses: retarget, input: ingest, params: {{robot: qinglong}}}}
  wave: {{uses: keyframes, params: {{file: {WAVE}, plot: false}}}}
  validate: {{uses: validate, input: [retarget, wave], params: {{mode: free, plots: false, stiffness_floor: 8}}}}
  preview: {{uses: preview, input: wave, params: {{frames: 3, width: 96, height: 128}}}}
"""


#: Waits on the player: generous, since a loaded machine renders WebGL in software slowly.
SLOW_MS = 120_000
#: Pause the player if it is playing, in one script turn (no animation frame in between).
PAUSE_JS = """() => {
  const play = document.getElementById('mf-play');
  const playing = play.textContent.includes('pause');
  if (playing) play.click();
  return {playing, frame: Number(document.getElementById('mf-frame').dataset.frame),
          last: Number(document.getElementById('mf-slider').max)};
}"""
#: The frame shown after the page has drawn five more animation frames.
FRAME_AFTER_REDRAWS_JS = """() => new Promise(done => {
  let n = 0;
  const step = () => (++n < 5 ? requestAnimationFrame(step)
                              : done(Number(document.getElementById('mf-frame').dataset.frame)));
  requestAnimationFrame(step);
})"""


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("report")
    (root / "clips").mkdir()
    (root / "clips" / "broken.bvh").write_text("HIERARCHY\nROOT hips\n{\n")
    (root / "pipeline.yaml").write_text(PIPELINE)
    cmd = [sys.executable, "-m", "runner.cli", "run", "pipeline.yaml", "--keep-going"]
    res = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=600)
    assert res.returncode == 1, res.stdout + res.stderr  # the broken clip fails, the rest runs
    return root / "outputs"


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (.ci/run installs it)")
def test_matrix_page(report: Path) -> None:
    index = report / "report" / "index.html"
    with open_page(index) as p:
        assert broken_links(p.page, index, report) == []
        cells = p.page.eval_on_selector_all(
            "table.matrix td.cell", "cs => cs.map(c => [c.dataset.status || '', c.innerText])"
        )
        rows = p.page.eval_on_selector_all("table.matrix td.clip", "cs => cs.map(c => c.innerText)")
        assert rows == ["arm_wave_qinglong", "broken"]
        assert cells[0][0] in ("good", "warn", "bad") and "physical" in cells[0][1]
        assert cells[1][0] == "failed"
        tip = p.page.inner_text("table.matrix tr:nth-child(3) td.cell .tip")
        assert "no MOTION section" in tip  # the failed ingest's one-line error, on hover
        widths = p.page.evaluate(
            "() => [window.innerWidth, ...[...document.querySelectorAll('table')]"
            ".filter(t => t.getBoundingClientRect().top < window.innerHeight)"
            ".map(t => t.getBoundingClientRect().right)]"
        )
        assert max(widths[1:]) <= widths[0], widths  # no first-screen table wider than the window
        assert p.page.query_selector(".nounit") is None  # every number has its unit
        SHOTS.mkdir(parents=True, exist_ok=True)
        p.page.hover("table.matrix td.cell >> nth=0")
        p.page.screenshot(path=str(SHOTS / "matrix.png"))
        assert not p.errors and not p.failed_requests, (p.errors, p.failed_requests)


@pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (.ci/run installs it)")
def test_clip_page_and_player(report: Path) -> None:
    page_path = report / "report" / "clips" / "arm_wave_qinglong.html"
    with open_page(page_path, height=900) as p:
        page = p.page
        assert broken_links(page, page_path, report) == []
        page.wait_for_function(
            "() => Number(document.getElementById('mf-view').dataset.meshes) > 0", timeout=SLOW_MS
        )
        meshes = int(page.get_attribute("#mf-view", "data-meshes"))
        assert meshes >= 30  # Qinglong's URDF visuals: 31 STL meshes and the torso box
        assert page.get_attribute("#mf-frame", "data-frame") == "0"
        page.click("#mf-play")
        page.wait_for_function(
            "() => Number(document.getElementById('mf-frame').dataset.frame) > 10", timeout=SLOW_MS
        )
        # Playback follows the wall clock: on a loaded machine the 5 s clip may have played to
        # its end (and stopped itself) before the test acts, and a click then would restart it.
        # So pause in one script turn, only while playing, then check nothing moves any more.
        paused = page.evaluate(PAUSE_JS)
        assert paused["playing"] or paused["frame"] == paused["last"], paused
        assert page.evaluate(FRAME_AFTER_REDRAWS_JS) == paused["frame"]  # paused: it stays
        assert page.inner_text("#mf-play").endswith("play")
        frame = paused["frame"]
        assert int(page.input_value("#mf-slider")) == frame  # the slider follows the player
        page.fill("#mf-slider", "120")
        page.dispatch_event("#mf-slider", "input")
        assert page.get_attribute("#mf-frame", "data-frame") == "120"
        assert page.query_selector(".nounit") is None
        assert page.evaluate("() => document.documentElement.scrollWidth <= window.innerWidth")
        assert page.query_selector_all("#mf-plots .uplot")  # the joint plots were drawn
        pictures = page.eval_on_selector_all("img", "is => is.map(i => [i.alt, i.naturalWidth])")
        assert ["preview", 3 * 96] in pictures  # no video: the kinematic preview stands in
        SHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SHOTS / "clip.png"))
        assert not p.errors and not p.failed_requests, (p.errors, p.failed_requests)


def test_report_has_no_copies_of_shared_meshes(report: Path) -> None:
    assets = report / "report" / "assets"
    assert [p.parent.name for p in (assets / "robots").glob("*/robot.js")] == ["qinglong"]
    pages = list((report / "report" / "clips").glob("*.data.js"))
    assert pages and all(p.stat().st_size < 200_000 for p in pages)  # trajectories, no meshes
    for licence in ("LICENSE.three", "LICENSE.uplot", "LICENSE.urdf-loader"):
        assert (assets / "vendor" / licence).is_file()


def test_zip_bundle_opens_offline(report: Path, tmp_path: Path) -> None:
    """`runner report --zip` holds the pages and every file they link to, nothing outside."""
    import re
    import zipfile

    bundle = tmp_path / "report.zip"
    cmd = [sys.executable, "-m", "runner.cli", "report", "pipeline.yaml", "--zip", str(bundle)]
    res = subprocess.run(cmd, cwd=report.parent, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with zipfile.ZipFile(bundle) as z:
        z.extractall(tmp_path / "unzipped")
        names = z.namelist()
    assert all(n.startswith("outputs/") and ".." not in n for n in names)
    root = tmp_path / "unzipped" / "outputs"
    pages = [root / "report" / "index.html", *(root / "report" / "clips").glob("*.html")]
    for page in pages:
        for ref in re.findall(r"(?:src|href)=['\"]([^'\"#?]+)", page.read_text()):
            assert (page.parent / ref).is_file(), (page.name, ref)
    assert any(n.endswith("preview/arm_wave_qinglong/preview.png") for n in names)
    assert not any(n.endswith((".npz", ".mcap")) for n in names)  # links only, not the cache
