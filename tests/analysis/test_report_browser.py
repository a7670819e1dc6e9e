"""The report in a real browser: headless Chromium opens ``index.html`` from the file system
(no server, no network), every image decodes, every link resolves, the tables are in the
rendered DOM, and a screenshot is saved for people to look at."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import os
import re
import shutil
import subprocess
import warnings
from html.parser import HTMLParser
from pathlib import Path

import pytest
from report_sessions import record_sessions

from analysis.report import write_report

CHROMIUM = shutil.which("chromium") or (
    "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None
)
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
# Where CI keeps the screenshot (an artifact); defaults to the test's temporary folder.
SCREENSHOT_DIR = os.environ.get("PHRI_SCREENSHOT_DIR")

if CHROMIUM is None:
    warnings.warn(
        "CHROMIUM NOT FOUND: the report browser test is SKIPPED. Install Debian's "
        "`chromium` package (apt-get install chromium) to run it.",
        stacklevel=1,
    )

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="CHROMIUM NOT FOUND (install Debian's `chromium`): report not checked in a browser",
    ),
]

# Added to a copy of the page only: after load, stamp each image with its decoded size so
# --dump-dom shows whether the browser could load it. The page itself carries no script;
# the copy keeps its Content-Security-Policy (only inline scripts are allowed in addition),
# so images are still loaded under the policy the report ships with.
PROBE = """<script>
window.addEventListener('load', () => {
  for (const img of document.images) {
    img.setAttribute('data-loaded', img.complete && img.naturalWidth > 0 ? 'yes' : 'no');
    img.setAttribute('data-size', img.naturalWidth + 'x' + img.naturalHeight);
  }
  document.body.setAttribute('data-probe', 'done');
});
</script>"""


def _chromium(profile: Path, *arguments: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *arguments],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


class Attributes(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[dict[str, str]] = []
        self.links: list[str] = []
        self.tables: list[str] = []
        self.body: dict[str, str] = {}

    def handle_starttag(self, tag, attrs):
        attributes = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(attributes)
        elif tag == "a":
            self.links.append(attributes["href"])
        elif tag == "table":
            self.tables.append(attributes.get("class", ""))
        elif tag == "body":
            self.body = attributes


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sessions")
    record_sessions(root, participants=4, abort_on=frozenset({(2, 5)}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return write_report(root, tmp_path_factory.mktemp("browser") / "report")


def test_report_in_headless_chromium(report, tmp_path):
    page = report.read_text(encoding="utf-8")
    assert "<script" not in page
    probe_page = report.with_name("index.probe.html")
    probe_page.write_text(
        page.replace(
            "default-src 'none';", "default-src 'none'; script-src 'unsafe-inline';"
        ).replace("</body>", PROBE + "</body>"),
        encoding="utf-8",
    )
    url = probe_page.resolve().as_uri()
    dumped = _chromium(tmp_path / "profile", "--virtual-time-budget=10000", "--dump-dom", url)
    assert dumped.returncode == 0, dumped.stderr[-2000:]
    dom = Attributes()
    dom.feed(dumped.stdout)
    assert dom.body.get("data-probe") == "done", "the page did not finish loading"
    assert len(dom.images) == 4
    for image in dom.images:
        assert image.get("data-loaded") == "yes", f"{image['src']} did not load in Chromium"
        width, height = map(int, image["data-size"].split("x"))
        assert width > 500 and height > 200, image
    for href in dom.links:
        if href.startswith("#"):
            assert f'id="{href[1:]}"' in dumped.stdout
        else:
            assert (report.parent / href).resolve().is_file(), href
    assert {"anova", "tukey", "reliability", "table1", "participants", "excluded"} <= set(
        dom.tables
    )
    assert re.search(r"F\(1, \d+\) = \d+\.\d\d", dumped.stdout)

    out_dir = Path(SCREENSHOT_DIR) if SCREENSHOT_DIR else tmp_path
    out_dir.mkdir(parents=True, exist_ok=True)
    screenshot = out_dir / "report_screenshot.png"
    shot = _chromium(
        tmp_path / "profile-shot",
        "--window-size=1280,6000",
        "--hide-scrollbars",
        f"--screenshot={screenshot}",
        report.resolve().as_uri(),  # the page itself, exactly as shipped
    )
    assert shot.returncode == 0, shot.stderr[-2000:]
    data = screenshot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 100_000
