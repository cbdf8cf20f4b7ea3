"""report.html, the reproduction report as one page: self-contained, every
thesis row one click from its figure, and checked in a real browser
(headless Chromium, Debian's ``chromium``): every figure loaded and visible,
every table shown and sortable, the verdict at the top; the screenshot kept
in ``ci-artifacts/`` (or $HM440_ARTIFACTS)."""
from __future__ import annotations

import json
import os
import pathlib
import re
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
REQUIRED = bool(os.environ.get("HM440_REQUIRE_THIRD_PARTY"))


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    why = "no headless Chromium (Debian package chromium)"
    if REQUIRED:
        pytest.fail(f"{why}; required here (HM440_REQUIRE_THIRD_PARTY)")
    pytest.skip(why)


def _browser(exe, *args, timeout=180):
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--no-first-run", "--disable-dev-shm-usage", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def test_the_page_stands_alone_and_links_every_row_to_its_figure(short_reproduction):
    out, _ = short_reproduction
    page = (out / "report.html").read_text()
    # nothing outside the file: every image inline, no script or style from elsewhere
    assert not re.search(r'<(img|script|link)[^>]+(src|href)="(?!data:|#)', page)
    ids = set(re.findall(r'<figure id="([^"]+)"', page))
    assert ids == {p.stem for p in (out / "figures").glob("*.png")}
    # every thesis row's figure link lands on a figure of the page
    links = re.findall(r'<a href="#([^"]+)">', page)
    assert links and set(links) <= ids, set(links) - ids
    rows = re.findall(r"<tr>\s*<td>[^<]*</td>(?:\s*<td[^>]*>.*?</td>)*?\s*</tr>", page, re.S)
    assert rows
    # the verdict is the page's first paragraph
    first = re.search(r"<p>(.*?)</p>", page, re.S).group(1)
    assert re.fullmatch(r"<strong>thesis rows: \d+ of \d+ met, .*</strong>", first)


_CHECK = """
<script>
window.addEventListener("load", () => {
  const seen = el => { const r = el.getBoundingClientRect();
                       return r.width > 50 && r.height > 20 &&
                              getComputedStyle(el).visibility !== "hidden"; };
  const imgs = Array.from(document.images);
  const tables = Array.from(document.querySelectorAll("table"));
  // sort the thesis rows by "ours" (numbers as numbers), then back
  const claims = tables.find(t => t.rows[0].textContent.includes("thesis") &&
                                  t.rows[0].textContent.includes("met"));
  const col = Array.from(claims.rows[0].cells).findIndex(c => c.textContent.trim() === "ours");
  claims.rows[0].cells[col].click();
  const asc = Array.from(claims.tBodies[0].rows).map(r => parseFloat(r.cells[col].textContent));
  claims.rows[0].cells[col].click();
  const desc = Array.from(claims.tBodies[0].rows).map(r => parseFloat(r.cells[col].textContent));
  const out = {images: imgs.length,
               loaded: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
               visible: imgs.filter(seen).length,
               tables: tables.length, tables_visible: tables.filter(seen).length,
               asc: asc, desc: desc,
               verdict: document.querySelector("p").textContent};
  const pre = document.createElement("pre");
  pre.id = "hm440-check";
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>
"""


def test_the_report_renders_in_a_real_browser(short_reproduction, tmp_path):
    exe = _chromium()
    out, _ = short_reproduction
    page = (out / "report.html").read_text()
    n_tables = page.count("<table>")
    probe = tmp_path / "probe.html"
    probe.write_text(page.replace("</body>", _CHECK + "</body>"))
    r = _browser(exe, "--virtual-time-budget=20000", "--dump-dom", probe.as_uri())
    m = re.search(r'<pre id="hm440-check">(.*?)</pre>', r.stdout, re.S)
    assert m, (r.returncode, r.stderr[-2000:])
    got = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    n_figs = len(list((out / "figures").glob("*.png")))
    assert got["images"] == got["loaded"] == got["visible"] >= n_figs, got
    assert got["tables"] == got["tables_visible"] == n_tables, got
    assert got["asc"] == sorted(got["asc"]) and got["desc"] == sorted(got["desc"], reverse=True)
    assert got["verdict"].startswith("thesis rows: ")
    # the screenshot: the verdict and the first figures on the first screen
    art = pathlib.Path(os.environ.get("HM440_ARTIFACTS", ROOT / "ci-artifacts"))
    art.mkdir(parents=True, exist_ok=True)
    shot = art / "report.png"
    shot.unlink(missing_ok=True)
    r = _browser(exe, "--window-size=1280,1000", f"--screenshot={shot}",
                 (out / "report.html").as_uri())
    assert shot.is_file(), r.stderr[-2000:]
    from matplotlib.image import imread

    img = imread(shot)[..., :3]
    assert img.shape[:2] == (1000, 1280)
    # not a blank page: the upper half (verdict and figures) is mostly drawn, with
    # colours (the plotted lines) beside the text's greys
    top = img[:500]
    assert (top.std(axis=2) > 0.15).mean() > 0.001 and (top < 0.9).mean() > 0.02
