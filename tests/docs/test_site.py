"""The documentation site: it builds with warnings as errors, its links resolve, and its
pages render in a headless browser with every image and nothing wider than the page.

The site is built once per test session, from ``docs/`` into a temporary folder
(``python -m sphinx -W -E -b html docs OUT``, as the README says).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

pytest.importorskip("sphinx", reason="the docs extra: pip install -e '.[docs]'")

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("site")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "-E", "-q", "-b", "html", str(DOCS), str(out),
         "-d", str(tmp_path_factory.mktemp("doctrees"))],
        capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return out


class _Links(HTMLParser):
    """Every href and src of a page, and every id it defines."""

    def __init__(self) -> None:
        super().__init__()
        self.links: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for key, value in attrs:
            if key == "id" and value:
                self.ids.add(value)
            if value and ((key == "href" and tag == "a") or (key == "src" and tag == "img")):
                self.links.append(value)


def _parse(page: Path) -> _Links:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def test_every_internal_link_and_image_resolves(site: Path) -> None:
    pages = sorted(site.rglob("*.html"))
    parsed = {p: _parse(p) for p in pages}
    broken = []
    for page, links in parsed.items():
        for link in links.links:
            parts = urlsplit(link)
            if parts.scheme or link.startswith("//"):
                continue                      # the web: not this site's business
            target = (page.parent / unquote(parts.path)).resolve() if parts.path else page
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                broken.append(f"{page.relative_to(site)}: {link}")
            elif parts.fragment and target.suffix == ".html":
                ids = parsed[target].ids if target in parsed else _parse(target).ids
                if parts.fragment not in ids:
                    broken.append(f"{page.relative_to(site)}: {link} (no such anchor)")
    assert not broken, "\n".join(broken[:40])


def test_the_site_has_its_parts(site: Path) -> None:
    text = {p.relative_to(site).as_posix(): p.read_text(encoding="utf-8")
            for p in site.rglob("*.html")}
    for page in ("getting-started.html", "design.html", "measurements.html",
                 "reference/cli.html", "reference/experiment-format.html",
                 "howto/monte-carlo.html", "tutorials/01_paper_experiment.html"):
        assert page in text, page
    # the tutorials carry their stored figures
    assert len(re.findall(r"<img", text["tutorials/01_paper_experiment.html"])) >= 2
    # the CLI reference has every command, from the parser
    from qpformation.cli import build_parser

    commands = next(a for a in build_parser()._actions if hasattr(a, "choices")
                    and isinstance(a.choices, dict)).choices
    for name in commands:
        assert f"qpformation {name}" in text["reference/cli.html"], name
    # the API reference documents every public name of the front
    import qpformation

    api = "".join(v for k, v in text.items() if k.startswith("reference/api/"))
    for name in qpformation.__all__:
        assert re.search(rf'id="qpformation(\.\w+)*\.{re.escape(name)}"', api), name


_WRAPPER = """<!DOCTYPE html>
<html><body style="margin:0">
<iframe id="page" src="PAGE" style="width:WIDTHpx;height:900px;border:0"></iframe>
<pre id="probe"></pre>
<script>
window.addEventListener("load", () => {
  const doc = document.getElementById("page").contentDocument;
  const imgs = Array.from(doc.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);
  const d = doc.documentElement;
  document.getElementById("probe").textContent = JSON.stringify({
    images: imgs.length, undecoded: bad, scrollWidth: d.scrollWidth,
    clientWidth: d.clientWidth});
});
</script>
</body></html>
"""


@pytest.mark.skipif(CHROMIUM is None, reason="no headless browser: apt-get install chromium "
                                             "(Debian) to run this test")
@pytest.mark.parametrize("width", [1280, 412])
@pytest.mark.parametrize("page", ["index.html", "tutorials/02_closed_form_vs_qp.html",
                                  "reference/api/qpformation.qp.html",
                                  "reference/experiment-format.html"])
def test_pages_in_a_headless_browser(site: Path, page: str, width: int) -> None:
    """Offline, every image decodes and nothing is wider than a window of ``width`` px.

    The page is shown in a frame of that width (a headless window is at least 500 px
    wide), and read from the frame.
    """
    original = site / page
    wrapper = original.with_name(f"probe-{width}-{original.name}")
    wrapper.write_text(_WRAPPER.replace("PAGE", original.name).replace("WIDTH", str(width)))
    proc = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
         "--allow-file-access-from-files", "--window-size=1400,900",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--virtual-time-budget=10000",
         "--dump-dom", wrapper.as_uri()],
        capture_output=True, text=True, timeout=120)
    found = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout, re.S)
    assert found and found.group(1), proc.stderr[-2000:]
    probe = json.loads(found.group(1).replace("&quot;", '"'))
    assert probe["undecoded"] == [], probe
    assert probe["scrollWidth"] <= probe["clientWidth"] <= width, probe   # a scrollbar aside
    if page.startswith("tutorials/"):
        assert probe["images"] >= 2, probe
