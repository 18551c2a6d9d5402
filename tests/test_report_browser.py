"""report.html as a reader sees it: opened in headless Chromium, checked for raw Markdown,
tables wider than the page and images that do not load, with a screenshot kept.

The page's own findings are written into a copy of it by a small script, and read back with
``--dump-dom``: no DevTools protocol, no browser driver.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from quadafc.study import StudyConfig, run_study
from quadafc.study.paper import SENSITIVITY, sensitivity_table
from quadafc.study.report import write_study

WIDTH = 1280
NARROW = 600

# Runs at the load event, when the embedded (data:) images have decoded.
PROBE = """
<script>
window.addEventListener("load", () => {
  const found = {
    viewport: window.innerWidth,
    page_width: document.documentElement.scrollWidth,
    images: [], tables: [], raw: [],
  };
  for (const img of document.images)
    found.images.push({alt: img.alt, loaded: img.complete && img.naturalWidth > 0});
  for (const t of document.querySelectorAll("table")) {
    const box = t.parentElement;
    found.tables.push({
      head: t.rows[0].innerText.slice(0, 60),
      width: t.scrollWidth, room: box.clientWidth,
      box_right: box.getBoundingClientRect().right,
    });
  }
  const walk = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
  while (walk.nextNode()) {
    const node = walk.currentNode, tag = node.parentElement.tagName;
    if (tag === "SCRIPT" || tag === "STYLE") continue;
    const text = node.textContent;
    if (/`|\\*\\*|\\|\\s*-{3}|!\\[|\\]\\(/.test(text) || /^\\s*([-*+] |#{1,6} )/m.test(text))
      found.raw.push(text.slice(0, 80));
  }
  const out = document.createElement("pre");
  out.id = "probe-findings";
  out.textContent = JSON.stringify(found);
  document.body.appendChild(out);
});
</script>
"""


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.fail(
            "chromium is not installed: this test opens report.html in a real headless browser. "
            "Install it with `apt-get update && apt-get install -y chromium` (.ci/run does)."
        )
    return exe


def _run(exe: str, tmp: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [
        exe,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        f"--user-data-dir={tmp / 'chromium-profile'}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def _findings(exe: str, page: Path, tmp: Path, width: int) -> dict:
    probed = page.with_name(f"probed-{width}.html")
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    proc = _run(
        exe,
        tmp,
        f"--window-size={width},2000",
        "--virtual-time-budget=10000",
        "--dump-dom",
        probed.as_uri(),
    )
    m = re.search(r'<pre id="probe-findings">(.*?)</pre>', proc.stdout, flags=re.S)
    assert m, f"the probe wrote no findings; chromium said: {proc.stderr[-2000:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The full report of a short (6 s) study, with a sensitivity table of every variant."""
    out = tmp_path_factory.mktemp("report")
    res = run_study(StudyConfig(duration=6.0))
    write_study(res, out, sensitivity=sensitivity_table({label: res for label in SENSITIVITY}))
    return out / "report.html"


def test_report_reads_cleanly_in_a_browser(report, tmp_path):
    exe = _chromium()
    found = _findings(exe, report, tmp_path, WIDTH)
    assert found["viewport"] == WIDTH
    assert not found["raw"], f"raw Markdown shown on the page: {found['raw']}"
    images = found["images"]
    assert len(images) == len(list((report.parent / "figures").glob("*.png"))) > 0
    assert all(i["loaded"] for i in images), [i["alt"] for i in images if not i["loaded"]]
    assert found["page_width"] <= WIDTH, f"page is {found['page_width']} px wide"
    assert len(found["tables"]) >= 6
    for t in found["tables"]:
        # at desktop width every table fits its column without scrolling
        assert t["width"] <= t["room"] and t["box_right"] <= WIDTH, t

    shot = tmp_path / "report.png"
    proc = _run(exe, tmp_path, f"--window-size={WIDTH},2000", f"--screenshot={shot}",
                report.as_uri())  # fmt: skip
    assert shot.stat().st_size > 10_000, proc.stderr[-2000:]


def test_narrow_window_scrolls_tables_not_the_page(report, tmp_path):
    found = _findings(_chromium(), report, tmp_path, NARROW)
    assert found["page_width"] <= NARROW, f"page is {found['page_width']} px wide"
    assert all(t["box_right"] <= NARROW for t in found["tables"]), found["tables"]
    assert any(t["width"] > t["room"] for t in found["tables"])  # the scroll containers work
