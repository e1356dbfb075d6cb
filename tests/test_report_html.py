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


def _browser_check(tmp_path, page, *, min_images=2, min_links=3):
    """Load `page` in headless Chromium: its self-check passes, no console errors, and a
    screenshot is written."""
    base = [CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}"]
    run = subprocess.run(
        [*base, "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120
    )
    m = re.search(r'data-check="([^"]*)"', run.stdout)
    assert m, "the page's self-check did not run: " + run.stderr[-2000:]
    check = json.loads(m.group(1).replace("&quot;", '"'))
    assert check["ok"], check
    assert check["images"] >= min_images and check["links"] >= min_links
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
    return check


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
    _browser_check(tmp_path, page)


@pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (apt-get install chromium)")
def test_report_with_work_precision_and_deviations_in_headless_browser(tmp_path):
    """A report from synthetic scene results (no scene runs): the quantities table with
    an ``explained`` link, the corrections section, a work–precision page."""
    from pde_granular.report import write_report

    keys = ("scheme", "solver", "resolution", "wall_s", "error", "reference")
    results = {
        "couette-bifurcation": {
            "scene": "couette-bifurcation",
            "params": {"S0": 0.1},
            "W_sliding_edge": 2.875,
            "W_bistable_high": 3.5,
            "error_estimate": 0.125,
            "wall_time_s": 1.0,
        },
        "front": {
            "scene": "front",
            "params": {"delta": 0.3},
            "front_speed": 0.28284,
            "error_estimate": 1e-4,
            "wall_time_s": 1.0,
            "work_precision": [
                dict(zip(keys, ("first-order", "euler", n, 0.1 * n, 1e-2 / n, "closed form")))
                for n in (1, 2, 4)
            ],
        },
    }
    out = tmp_path / "rep"
    write_report(out, results, {}, quick=True)
    page = out / "index.html"
    text = page.read_text()
    assert '<span class="explained">explained</span>' in text
    assert 'id="paper-note-1"' in text and 'id="deviations-found-in-couette-bifurcation"' in text
    check = _browser_check(tmp_path, page, min_images=1, min_links=10)
    assert check["dead_links"] == []
