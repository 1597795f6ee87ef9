"""Render ``report.html`` in headless Chromium: sections present, figures not blank (issue 7).

Needs the Debian packages ``chromium`` (and ``chromium-driver``), installed by ``.ci/run``;
skipped with the reason when no Chromium binary is found.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

import campaign_toys as toys
from hmas.campaign import CampaignOptions
from hmas.cli.reproduce import reproduce
from hmas.scenarios.registry import unregister

pytestmark = pytest.mark.chromium

CHROMIUM = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser",
                                                       "google-chrome")) if p), None)

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--hide-scrollbars"]


def _chromium(args: list[str], tmp_path) -> subprocess.CompletedProcess:
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}", *args],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed "
                    "(apt-get install chromium chromium-driver; .ci/run does it)")
def test_report_renders_with_sections_and_non_blank_figures(tmp_path):
    toys.register_toy()
    try:
        out, status = reproduce(["toy"], out=tmp_path / "o", quick=True,
                                options=CampaignOptions(backend="serial", progress=False))
    finally:
        unregister("toy")
    assert status == {"toy": "ok"}
    url = (out / "report.html").resolve().as_uri()

    dom = _chromium(["--dump-dom", url], tmp_path)
    assert dom.returncode == 0, dom.stderr[-2000:]
    html = dom.stdout
    for needle in ("<h1>hmas reproduction report</h1>", 'id="summary"', 'id="toy"',
                   "<h2>Toy experiment</h2>", "reproduced", "Campaigns", "Parameters",
                   'src="data:image/png;base64,'):
        assert needle in html, needle

    shot = tmp_path / "shot.png"
    r = _chromium([f"--screenshot={shot}", "--window-size=1200,1800", url], tmp_path)
    assert r.returncode == 0 and shot.is_file(), r.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)[..., :3]  # floats in [0, 1]
    assert img.shape[0] >= 1000 and img.std() > 0.05  # the page is not blank
    # the toy figure has a pure red square: find it on the page and check the figure region
    red = (img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] < 0.15)
    assert red.sum() > 5000, "the embedded figure was not drawn"
    ys, xs = np.nonzero(red)
    region = img[ys.min():ys.max() + 1, xs.min():xs.max() + 1]
    assert region.reshape(-1, 3).std(axis=0).max() > 0.05  # red square plus blue points
    blue = (region[..., 2] > 0.6) & (region[..., 0] < 0.4)
    assert blue.sum() > 20, "the data points of the figure are missing"
