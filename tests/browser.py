"""Open a static page in headless Chromium (Debian's, through Playwright) and report what loaded."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import NamedTuple

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


class PageLoad(NamedTuple):
    images: list[tuple[str, int]]  # (src, naturalWidth)
    videos: list[tuple[str, float]]  # (src, duration s)
    errors: list[str]  # console errors and page errors
    failed_requests: list[str]


def load_page(path: Path) -> PageLoad:
    """Load ``path`` offline; wait until every image decoded and every video has metadata."""
    with open_page(path) as p:
        images = p.page.evaluate(
            "() => [...document.images].map(i => [i.getAttribute('src'), i.naturalWidth])"
        )
        videos = p.page.evaluate(
            "() => [...document.querySelectorAll('video')].map(v => [v.getAttribute('src'), v.duration])"
        )
    return PageLoad(
        [tuple(i) for i in images], [tuple(v) for v in videos], p.errors, p.failed_requests
    )


def relative_under(page: Path, src: str, root: Path) -> bool:
    """True when ``src`` is a relative link from ``page`` that resolves to a file under ``root``."""
    if src.startswith(("/", "file:", "http:", "https:", "data:")):
        return False
    target = (page.parent / src).resolve()
    return target.is_file() and (page.parent / src).absolute().as_posix().startswith(
        root.absolute().as_posix()
    )


LINKS_JS = """() => [
  ...[...document.querySelectorAll('a[href]')].map(e => ['a', e.getAttribute('href')]),
  ...[...document.querySelectorAll('img[src]')].map(e => ['img', e.getAttribute('src')]),
  ...[...document.querySelectorAll('video[src]')].map(e => ['video', e.getAttribute('src')]),
  ...[...document.querySelectorAll('script[src]')].map(e => ['script', e.getAttribute('src')]),
  ...[...document.querySelectorAll('link[href]')].map(e => ['link', e.getAttribute('href')]),
]"""


class OpenPage(NamedTuple):
    page: object  # playwright Page
    errors: list[str]
    failed_requests: list[str]


def open_page(path: Path, width: int = 1280, height: int = 800):
    """A context manager: ``path`` loaded offline in headless Chromium, every image decoded
    and every video's metadata read; yields an OpenPage to interact with."""
    import contextlib

    from playwright.sync_api import sync_playwright

    @contextlib.contextmanager
    def run():
        errors: list[str] = []
        failed: list[str] = []
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.on("requestfailed", lambda r: failed.append(r.url))
                page.goto(path.as_uri(), wait_until="load")
                page.evaluate(
                    "() => Promise.all([...document.images].map(i => { i.loading = 'eager'; return i.decode(); }))"
                )
                page.wait_for_function(
                    "() => [...document.querySelectorAll('video')].every(v => v.readyState >= 1)",
                    timeout=60000,
                )
                yield OpenPage(page, errors, failed)
            finally:
                browser.close()

    return run()


def broken_links(page, page_path: Path, root: Path) -> list[str]:
    """Every link, image, video, script and stylesheet of the page that is not a relative
    path to a file under ``root`` (fragments ignored; in-page ``#anchors`` allowed)."""
    bad = []
    for kind, ref in page.evaluate(LINKS_JS):
        target = ref.split("#", 1)[0]
        if not target:
            continue
        if not relative_under(page_path, target, root):
            bad.append(f"{kind} {ref}")
    return bad
