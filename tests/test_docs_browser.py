"""The built documentation site in a real browser: headless Chromium (Debian's, `make install-chromium`)
opens the landing page and the reference pages from a local web server; each must render (a
screenshot that is not blank) and the config reference, as the browser builds it, must list every key
of every scene's model.

Chromium runs with the flags this machine needs (no sandbox as root, no GPU, and no background
networking: there is no network, and its connections would be refused by the dozen)."""

from __future__ import annotations

import functools
import http.server
import shutil
import subprocess
import sys
import threading
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from simshear import reference
from simshear.config import MODELS

ROOT = Path(__file__).resolve().parents[1]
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
    "--hide-scrollbars",
]

pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (make install-chromium)")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built from docs/ (as `make docs` builds it) and served on 127.0.0.1."""
    pytest.importorskip("mkdocs", reason="the docs extra (make install)")
    out = tmp_path_factory.mktemp("site")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                       capture_output=True, text=True, env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
                       timeout=300, check=False)  # fmt: skip
    assert r.returncode == 0, r.stderr
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def _chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile{len(list(tmp_path.glob('profile*')))}"
    return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True,
                          text=True, timeout=120, check=False)  # fmt: skip


def _screenshot(tmp_path: Path, url: str, name: str) -> np.ndarray:
    from matplotlib.image import imread

    png = tmp_path / f"{name}.png"
    r = _chromium(tmp_path, f"--screenshot={png}", "--window-size=1280,1600", url)
    assert png.is_file(), f"no screenshot of {url}: {r.stderr[-2000:]}"
    return imread(png)[..., :3]


def _not_blank(img: np.ndarray) -> None:
    """A rendered page: text and graphics cover part of it, in more than one colour."""
    grey = img.mean(axis=2)
    ink = grey < 0.85  # not white or near-white background
    assert ink.mean() > 0.01, f"only {ink.mean():.2%} of the screenshot is not background"
    assert grey.std() > 0.05, "the screenshot is one flat colour"
    assert len(np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50  # text, links, the header


class _Ids(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.ids: list[str] = []
        self.title = ""
        self._in_title = False

    def handle_starttag(self, tag, attrs):
        self._in_title = tag == "title"
        self.ids += [v for k, v in attrs if k == "id" and v]

    def handle_data(self, data):
        if self._in_title:
            self.title += data

    def handle_endtag(self, tag):
        self._in_title = False


def _dom(tmp_path: Path, url: str) -> _Ids:
    r = _chromium(tmp_path, "--dump-dom", url)
    assert r.returncode == 0 and "<html" in r.stdout, r.stderr[-2000:]
    p = _Ids()
    p.feed(r.stdout)
    return p


# the landing page in the fast suite (the config reference's keys are checked in the browser below);
# the reference pages, each a Chromium start of about 3.5 s, in the slow suite
@pytest.mark.parametrize(
    "page",
    [
        "",
        *(
            pytest.param(p, marks=pytest.mark.slow)
            for p in ("reference/config/", "reference/cli/", "reference/python-api/")
        ),
    ],
)
def test_the_page_renders(site, tmp_path, page):
    img = _screenshot(tmp_path, f"{site}/{page}", page.strip("/").replace("/", "_") or "index")
    _not_blank(img)


def test_the_config_reference_in_the_browser_lists_every_key(site, tmp_path):
    dom = _dom(tmp_path, f"{site}/reference/config/")
    assert "Config keys" in dom.title
    for scene in MODELS:
        expected = {reference.key_anchor(scene, k.key) for k in reference.config_keys(scene)}
        shown = {i for i in dom.ids if i.startswith(f"key-{scene}-")}
        assert shown == expected, (scene, sorted(expected ^ shown)[:10])
        assert len(expected) > 10


def test_the_landing_page_links_the_sections(site, tmp_path):
    r = _chromium(tmp_path, "--dump-dom", f"{site}/")
    for href in ("getting-started/", "tutorials/", "how-to/", "reference/", "explanation/"):
        assert f'href="{href}' in r.stdout or f'href="./{href}' in r.stdout, href
