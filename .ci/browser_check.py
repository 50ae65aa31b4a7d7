#!/usr/bin/env python3
"""Opens a codedcam HTML report in headless Chromium and checks that a person would see it.

Usage: browser_check.py REPORT.html [--screenshot OUT.png] [--chromium /usr/bin/chromium]

Checks, exiting 1 with a message when one fails:
  * the page logs nothing to the console (Chromium's log, --enable-logging=stderr, gives no level, and the
    page has no scripts: any message is a failure), and no uncaught exception or console.error (probe);
  * every <img> decoded (naturalWidth > 0 once the page has loaded) and no resource failed to load: a copy of
    the page with a small probe script first in <head> records load errors and image sizes into the DOM,
    which --dump-dom returns;
  * a screenshot of the page is not blank: the grey levels' standard deviation is above 20 (of 255) and
    more than 2 % of the pixels are not background.

Python standard library only (the PNG screenshot is decoded here), so CI installs nothing but Chromium.
"""

import argparse
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import zlib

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

# Runs before anything else on the page: records failed loads (capture phase sees <img> errors), uncaught
# exceptions and console.error calls; after the load event writes them, with every image's natural size,
# into <pre id="codedcam-probe"> for --dump-dom.
PROBE = """<script>
(function () {
  var errors = [];
  window.addEventListener('error', function (e) {
    var t = e.target;
    errors.push(t && t !== window ? 'failed to load <' + t.tagName + '>' : 'uncaught: ' + e.message);
  }, true);
  window.addEventListener('unhandledrejection', function (e) { errors.push('rejection: ' + e.reason); });
  var ce = console.error;
  console.error = function () { errors.push('console.error: ' + [].join.call(arguments, ' ')); ce.apply(console, arguments); };
  window.addEventListener('load', function () {
    var imgs = [].map.call(document.images, function (i) {
      return {complete: i.complete, w: i.naturalWidth, h: i.naturalHeight, alt: i.alt};
    });
    var pre = document.createElement('pre');
    pre.id = 'codedcam-probe';
    pre.textContent = JSON.stringify({errors: errors, images: imgs});
    document.body.appendChild(pre);
  });
})();
</script>"""


def chromium(exe, profile, args, timeout=120):
    cmd = [exe] + FLAGS + ["--user-data-dir=" + profile] + args
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def console_errors(stderr):
    """Every console message in Chromium's log. Its lines (INFO:CONSOLE) do not say the level, and a report has
    no scripts of its own, so any message at all (an exception, a security or loading complaint) fails."""
    return [line for line in stderr.splitlines() if ":CONSOLE" in line or "Uncaught" in line]


def png_grey(path):
    """Decodes an 8-bit, non-interlaced PNG (what Chromium writes) to (width, height, grey rows)."""
    data = open(path, "rb").read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(path + ": not a PNG")
    pos, idat, w = 8, b"", None
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        chunk = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", chunk)
            if depth != 8 or interlace:
                raise ValueError("%s: %d-bit or interlaced PNG" % (path, depth))
            channels = {0: 1, 2: 3, 4: 2, 6: 4}[colour]
        elif kind == b"IDAT":
            idat += chunk
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = w * channels
    prev = bytearray(stride)
    rows = []
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 255
        prev = line
        rgb = channels >= 3
        rows.append([
            (line[x * channels] * 3 + line[x * channels + 1] * 6 + line[x * channels + 2]) // 10 if rgb
            else line[x * channels]
            for x in range(w)
        ])
    return w, h, rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report")
    ap.add_argument("--screenshot", help="where to keep the screenshot (default: a temporary file)")
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    a = ap.parse_args()
    html = open(a.report, encoding="utf-8").read()
    failures = []
    with tempfile.TemporaryDirectory() as tmp:
        url = "file://" + os.path.abspath(a.report)
        shot = a.screenshot or os.path.join(tmp, "shot.png")
        # 1. The page as it is: console errors, and the screenshot.
        r = chromium(a.chromium, os.path.join(tmp, "p1"),
                     ["--enable-logging=stderr", "--v=0", "--window-size=1200,2000",
                      "--screenshot=" + os.path.abspath(shot), url])
        if r.returncode != 0 or not os.path.isfile(shot):
            failures.append("chromium --screenshot failed (exit %d): %s" % (r.returncode, r.stderr[-2000:]))
        failures += ["console: " + e for e in console_errors(r.stderr)]
        # 2. A copy with the probe: load errors and every image's natural size.
        m = re.search(r"<head[^>]*>", html)
        if not m:
            failures.append("the page has no <head>")
        else:
            probe_page = os.path.join(tmp, "probe.html")
            with open(probe_page, "w", encoding="utf-8") as f:
                f.write(html[:m.end()] + PROBE + html[m.end():])
            r = chromium(a.chromium, os.path.join(tmp, "p2"),
                         ["--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000", "--dump-dom",
                          "file://" + probe_page])
            failures += ["console (probe): " + e for e in console_errors(r.stderr)]
            found = re.search(r'<pre id="codedcam-probe">(.*?)</pre>', r.stdout, re.S)
            if not found:
                failures.append("the probe did not report (the load event never came): " + r.stderr[-2000:])
            else:
                text = found.group(1).replace("&lt;", "<").replace("&gt;", ">").replace("&quot;", '"')
                probe = json.loads(text.replace("&amp;", "&"))
                failures += probe["errors"]
                imgs = probe["images"]
                if not imgs:
                    failures.append("the page has no images")
                for i, img in enumerate(imgs):
                    if not img["complete"] or img["w"] <= 0 or img["h"] <= 0:
                        failures.append("image %d (%s) did not decode: %s" % (i, img["alt"], img))
                print("images: %d decoded" % sum(1 for i in imgs if i["w"] > 0))
        # 3. The screenshot is not blank.
        if os.path.isfile(shot):
            w, h, rows = png_grey(shot)
            n = w * h
            flat = [v for row in rows for v in row]
            mean = sum(flat) / n
            sd = (sum((v - mean) ** 2 for v in flat) / n) ** 0.5
            background = max(set(flat[:: max(1, n // 20000)]), key=flat[:: max(1, n // 20000)].count)
            ink = sum(1 for v in flat if abs(v - background) > 24) / n
            print("screenshot: %d x %d, grey mean %.1f, standard deviation %.1f, %.1f %% not background"
                  % (w, h, mean, sd, 100 * ink))
            if sd <= 20 or ink <= 0.02:
                failures.append("the screenshot looks blank (standard deviation %.1f, %.1f %% ink)" % (sd, 100 * ink))
    if failures:
        print("browser check of %s FAILED:" % a.report, file=sys.stderr)
        for f in failures:
            print("  " + f, file=sys.stderr)
        return 1
    print("browser check of %s: ok" % a.report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
