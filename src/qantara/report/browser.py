"""A headless-Chromium screenshot of a report page, and what the browser complained about.

The check a person makes by opening the page, done by a program: the page renders, it is
not blank, every image it references loads, and the browser logs no error. Headless
Chromium does not log a failed image load, so the images are checked on a probe copy of
the page whose <img> tags mark themselves broken on error (read back with --dump-dom);
the page itself carries no script.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ..errors import QantaraError

COMPLAINTS = ("ERR_FILE_NOT_FOUND", "Failed to load resource", "Uncaught", "CONSOLE")
MARK = (
    "<img onerror=\"this.setAttribute('data-broken','1');"
    "console.error('broken image '+this.getAttribute('src'))\" "
)


def find_chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def missing_images(index: str | os.PathLike) -> list[str]:
    """Image sources in the page that are not files beside it."""
    index = Path(index)
    srcs = re.findall(r"src='([^']+)'", index.read_text())
    return [s for s in srcs if not (index.parent / s).is_file()]


def _chromium(args: list[str], url: str) -> subprocess.CompletedProcess:
    browser = find_chromium()
    if browser is None:
        raise QantaraError("no chromium on the PATH (Debian: apt-get install chromium)")
    base = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars"]
    base += ["--enable-logging=stderr", "--v=0", "--virtual-time-budget=3000"]
    return subprocess.run([*base, *args, url], capture_output=True, text=True, timeout=180)


def broken_images(index: str | os.PathLike) -> list[str]:
    """Image sources that the browser failed to load, from a probe copy of the page."""
    index = Path(index).resolve()
    probe = index.with_name(f".probe-{index.name}")
    probe.write_text(index.read_text().replace("<img ", MARK))
    try:
        proc = _chromium(["--dump-dom"], probe.as_uri())
    finally:
        probe.unlink(missing_ok=True)
    tags = re.findall(r"<img[^>]*>", proc.stdout)
    return [re.search(r'src="([^"]*)"', t)[1] for t in tags if 'data-broken="1"' in t]


def screenshot(
    index: str | os.PathLike, out_png: str | os.PathLike, width: int = 1200, height: int = 2400
) -> dict:
    """Render `index` headless to `out_png`; returns {"complaints": the browser's error
    lines, "broken_images", "pixel_std", "dark_fraction"}. A QantaraError if there is no
    browser or it writes no image."""
    out_png = Path(out_png)
    out_png.unlink(missing_ok=True)
    size = f"--window-size={width},{height}"
    proc = _chromium([f"--screenshot={out_png}", size], Path(index).resolve().as_uri())
    if not out_png.exists():
        raise QantaraError(f"chromium wrote no screenshot: {proc.stderr[-1000:]}")
    from PIL import Image

    img = np.asarray(Image.open(out_png).convert("L"))
    lines = [ln for ln in proc.stderr.splitlines() if any(c in ln for c in COMPLAINTS)]
    return {
        "complaints": lines,
        "broken_images": broken_images(index),
        "pixel_std": float(img.std()),
        "dark_fraction": float((img < 128).mean()),
    }
