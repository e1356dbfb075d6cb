"""The HTML reproduction report: structure from the report's Markdown, and a real
headless browser (Chromium) loading it — every image decoded, every internal link
resolving, no console errors, a screenshot. The browser test is skipped where no
Chromium is installed (`.ci/run` installs Debian's package before running it)."""

import json
import re
import shutil
import subprocess

import pytest

from pde_granular.report_html import markdown_to_html, slug

MD = """# Title

Intro with `code`, **bold** and a [link](#scene-a).

| scene | status | wall time (s) |
|---|---|---|
| [scene-a](#scene-a) | agrees | 2.5 |
| [scene-b](#scene-b) | disagrees | 10 |

## scene-a

- item one
- item two

![fig](fig.png)

## scene-b

Text.
"""


def test_markdown_to_html_structure():
    page = markdown_to_html(MD)
    assert page.startswith("<!DOCTYPE html>")
    assert '<h2 id="scene-a">' in page and '<h2 id="scene-b">' in page
    assert '<table class="sortable">' in page
    assert page.count("<tr>") == 3
    assert '<img alt="fig" src="fig.png"' in page
    assert '<span class="disagrees">disagrees</span>' in page
    assert "<code>code</code>" in page and "<strong>bold</strong>" in page
    assert "<li>item two</li>" in page
    toc = re.search(r'<nav class="toc">(.*?)</nav>', page).group(1)
    assert '<a href="#scene-a">' in toc and '<a href="#scene-b">' in toc
    assert slug("Coverage of the error estimates") == "coverage-of-the-error-estimates"


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-logging=stderr",
    "--v=0",
    "--virtual-time-budget=5000",
]


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (apt-get install chromium)")
def test_report_in_headless_browser(tmp_path):
    from pde_granular.report import reproduce

    out = tmp_path / "rep"
    assert (
        reproduce(
            out,
            quick=True,
            only=["stability-diagram", "velocity-profile"],
            quiet=True,
            coverage=False,
        )
        == 0
    )
    page = out / "index.html"
    assert page.is_file()
    base = [CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    run = subprocess.run(
        [*base, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120
    )
    m = re.search(r'data-check="([^"]*)"', run.stdout)
    assert m, "the page's self-check did not run: " + run.stderr[-2000:]
    check = json.loads(m.group(1).replace("&quot;", '"'))
    assert check["ok"], check
    assert check["images"] >= 2 and check["links"] >= 3
    console = [ln for ln in run.stderr.splitlines() if "CONSOLE" in ln and "rror" in ln]
    assert not console, console
    shot = tmp_path / "shot.png"
    subprocess.run(
        [*base, f"--screenshot={shot}", "--window-size=1200,1600", page.as_uri()],
        capture_output=True,
        timeout=120,
    )
    assert shot.is_file() and shot.stat().st_size > 20_000
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
