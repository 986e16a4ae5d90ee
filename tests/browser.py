"""Headless Chromium for report tests: render a page and read back what rendered.

The report itself has no scripts; the check runs on a copy with a small script appended
that records, after load, which sections exist and whether each image decoded.
"""
from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-extensions", "--hide-scrollbars"]

PROBE = """<script>
window.addEventListener('load', function () {
  var imgs = Array.from(document.images).map(function (i) {
    return {id: i.closest('figure') ? i.closest('figure').id : '', ok: i.complete && i.naturalWidth > 0,
            w: i.naturalWidth, h: i.naturalHeight};
  });
  var secs = Array.from(document.querySelectorAll('section')).map(function (s) {
    return {id: s.id, h: s.getBoundingClientRect().height, text: s.innerText.length};
  });
  var pre = document.createElement('pre');
  pre.id = 'probe-result';
  pre.textContent = JSON.stringify({images: imgs, sections: secs});
  document.body.appendChild(pre);
});
</script>"""


def chromium():
    """Path of the chromium binary, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _run(args, timeout=120):
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([chromium(), *FLAGS, f"--user-data-dir={profile}", *args],
                              capture_output=True, text=True, timeout=timeout)


def rendered(html_path):
    """Load ``html_path`` (a copy with the probe) and return the probe's findings as a dict."""
    html_path = Path(html_path)
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / "probe.html"
        copy.write_text(html_path.read_text().replace("</body>", PROBE + "</body>"))
        proc = _run(["--virtual-time-budget=10000", "--dump-dom", copy.as_uri()])
    match = re.search(r'<pre id="probe-result">(.*?)</pre>', proc.stdout, re.S)
    if not match:
        raise RuntimeError(f"chromium rendered no probe result: {proc.stderr[-500:]}")
    text = match.group(1).replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">")
    return json.loads(text)


def screenshot(html_path, png_path, size=(1200, 2400)):
    """Save a screenshot of the page; returns the PNG path."""
    proc = _run([f"--window-size={size[0]},{size[1]}", f"--screenshot={png_path}",
                 Path(html_path).resolve().as_uri()])
    if not Path(png_path).exists():
        raise RuntimeError(f"chromium took no screenshot: {proc.stderr[-500:]}")
    return Path(png_path)
