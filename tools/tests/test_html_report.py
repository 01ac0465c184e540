"""HTML reports (issue 15 item 3) opened in a real browser: report.html of a
real run folder, runs/index.html and reproduction's REPORT.html, each loaded
by headless Chromium — every embedded figure decoded, the results table and
the links there, and a screenshot that is not blank."""
import json
import re
import shutil
import subprocess
from datetime import datetime, timezone

import numpy as np
import pytest
from PIL import Image

from rigcommon.config import REPO_ROOT, load_rig
from rigtools.scoring.reproduce_report import write_report as write_reproduction

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (tools/setup-system installs it)")


def opened(page, tmp_path):
    """The page's DOM after load (with the figure counts its script sets) and
    its screenshot, from one headless Chromium."""
    shot = tmp_path / (page.stem + ".png")
    out = subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                          f"--user-data-dir={tmp_path / 'chromium-profile'}", "--window-size=1200,1600",
                          "--virtual-time-budget=10000", "--dump-dom", f"--screenshot={shot}", page.as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    dom = out.stdout
    pixels = np.asarray(Image.open(shot).convert("L"), float)
    loaded = int(re.search(r'data-figures-loaded="(\d+)"', dom).group(1))
    broken = int(re.search(r'data-figures-broken="(\d+)"', dom).group(1))
    assert loaded == dom.count("<img"), (loaded, dom.count("<img"))
    return dom, loaded, broken, pixels


def not_blank(pixels, ink=0.02):
    """Something drawn: at least `ink` of the pixels clearly not background."""
    return pixels.std() > 5 and (pixels < 160).mean() > ink


@pytest.fixture(scope="module")
def reported(recorded_run):
    out = subprocess.run([RIG, "report", str(recorded_run), "--mcap"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    return recorded_run


def test_run_report_and_index_in_chromium(reported, tmp_path):
    recorded_run = reported
    page = recorded_run / "report.html"
    assert page.exists() and (recorded_run / "rig.mcap").exists()
    assert "src=\"data:image/png;base64," in page.read_text()          # self-contained
    dom, loaded, broken, pixels = opened(page, tmp_path)
    pngs = sorted(recorded_run.glob("*.png"))
    assert broken == 0 and loaded == len(pngs) >= 4, (loaded, broken, [p.name for p in pngs])
    assert "<table>" in dom and "final px" in dom and "Rig vs paper" in dom
    (r,) = json.loads((recorded_run / "results.json").read_text())
    assert f"{r['final_error_px']:.3f}" in dom and "0.24" in dom        # ours beside the paper's 0.24 px
    assert "Limit and lateness checks" in dom and "VISION_FEATURES → ARM_COMMAND" in dom
    assert 'href="rig.lcmlog.zst"' in dom and 'href="rig.mcap"' in dom
    assert not_blank(pixels)
    index = recorded_run.parent / "index.html"
    dom, loaded, broken, pixels = opened(index, tmp_path)
    assert f'href="{recorded_run.name}/report.html"' in dom and f"final {r['final_error_px']:.3f} px" in dom
    assert 'href="20261216-000000/rig.mcap"' in dom and not_blank(pixels, ink=0.002)   # a text page


def test_reproduction_report_html_in_chromium(reported, tmp_path):
    """REPORT.html as `rig reproduce` writes it, from the entries of a real run."""
    recorded_run = reported
    out = tmp_path / "reproduction"
    label = out / "ibvs-global"
    label.mkdir(parents=True)
    for png in recorded_run.glob("*.png"):
        shutil.copy(png, label / png.name)
    entry = {"label": "ibvs-global", "rig": "powercube7", "law": "ibvs-global", "weighting": None,
             "feed_forward": False, "command": "run --rig powercube7 --law ibvs-global --task positioning",
             "results": json.loads((recorded_run / "results.json").read_text()), "attempts": 1, "exit": 0,
             "seconds": 30.0, "log": str(recorded_run / "rig.lcmlog.zst")}
    write_reproduction(out, [entry], {}, load_rig("powercube7"), 3.0, datetime.now(timezone.utc), 30.0)
    page = out / "REPORT.html"
    dom, loaded, broken, pixels = opened(page, tmp_path)
    assert broken == 0 and loaded >= 4 + 5                        # Figs 15/16/21/22 and the run's figures
    assert "Seed 1 (KSOM, PowerCube 7-DOF): paper vs rig" in dom and dom.count("<table>") >= 4
    assert not_blank(pixels)
