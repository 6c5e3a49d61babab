#!/usr/bin/python3
"""End to end: the demo's report.html, made from real mastsim outputs, opened in headless Chromium.

  report_html_test.py --mastsim build/mastsim --script scripts/demo_report.py [--keep]

In a temporary folder T it renders one view (navcam_left, 1 spp), runs a small pointing experiment
(Navcam, 2 trials at 6 m, 1 spp) and a one-trial approach (1 spp) with the real binary, runs
demo_report.py on T, and
opens T/report.html in Chromium (--headless=new), driven through the DevTools protocol over a pipe
(--remote-debugging-pipe). From the browser it takes the rendered DOM, every image's decoded size,
and every console message, uncaught exception and browser log entry with its level. (Chromium's
--enable-logging=stderr prints a web page's console messages at INFO whatever their level, so the
level is read from the protocol; the stderr lines are kept for diagnostics.)

It checks: the page is one file with no script and no external resource; the sections' tables are
there (the absent experiments as "not run"), with the figures of T's report.json files; every <img> is a
data:image/png URI whose bytes are a PNG and which the browser decoded at the PNG's size; and the
browser logged no error. A self-check runs the same checks on a copy with a deliberate
console.error and an undecodable image, and fails unless both are caught.

Fails, never skips, when Chromium is missing. Each Chromium session is bounded by a timeout.
"""

import argparse
import base64
import fcntl
import html.parser
import json
import math
import os
import re
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import zlib

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
BROWSER_TIMEOUT_S = 60
# Each mastsim command's limit; instrumented builds multiply it (MASTSIM_TEST_TIME_SCALE,
# tests/CMakeLists.txt). The browser's limit is Chromium's own and is not scaled.
COMMAND_TIMEOUT_S = 120 * int(os.environ.get("MASTSIM_TEST_TIME_SCALE", "1"))

# Tables the page has for T's outputs: the comparisons with the paper are always there.
EXPECTED_TABLES = ["glance", "views", "datasets", "table-v", "table-iv", "table-vi", "handoff-pn",
                   "handoff-nh", "approach-summary", "table-i"]
# Tables of experiments T did not run (the camera calibration), or that the page has no need of
# (the paper's Table I alone: table-i has it): absent. These sections say "not run".
ABSENT_TABLES = ["cameras", "table-i-paper"]
NOT_RUN_SECTIONS = ["camera-calibration", "mast-calibration", "handoff"]
EXPECTED_SECTIONS = ["at-a-glance", "simulated", "camera-calibration", "mast-calibration",
                     "pointing", "handoff", "approach", "plots"]
EXPECTED_IMAGES = ["navcam_left/image.png", "pointing/landing_errors.png", "approach/trajectory.png",
                   "approach/final_error.png"]

# What the browser hands back after the load: each image's decode result and size.
IMAGES_JS = """
Promise.all([...document.images].map(img => img.decode().then(
  () => ({alt: img.alt, src: img.currentSrc || img.src, ok: true,
          width: img.naturalWidth, height: img.naturalHeight}),
  e => ({alt: img.alt, src: img.currentSrc || img.src, ok: false, error: String(e),
         width: img.naturalWidth, height: img.naturalHeight}))))
  .then(r => JSON.stringify(r))
"""


class Failure(Exception):
    pass


# ---------------------------------------------------------------------------------------------
# Chromium through the DevTools protocol on a pipe: the browser reads commands on fd 3 and
# writes replies and events on fd 4, each message JSON ending in a NUL byte.


class Browser:
    def __init__(self, chromium, profile, stderr_path):
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def fds_3_and_4():
            # Move the pipe ends out of the way first, so that neither is overwritten.
            r = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD, 10)
            w = fcntl.fcntl(from_browser_w, fcntl.F_DUPFD, 10)
            os.dup2(r, 3)
            os.dup2(w, 4)

        args = [chromium, "--headless=new", "--disable-gpu", "--remote-debugging-pipe",
                # Containers and root: Chromium's sandbox needs user namespaces it rarely has.
                "--no-sandbox",
                f"--user-data-dir={profile}", "--no-first-run", "--no-default-browser-check",
                "--disable-extensions", "--disable-background-networking", "--disable-sync",
                "--disable-component-update", "--mute-audio", "--hide-scrollbars",
                "--window-size=1280,1024", "--enable-logging=stderr", "--v=0", "about:blank"]
        self._stderr = open(stderr_path, "w")
        self.stderr_path = stderr_path
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=self._stderr,
                                     stderr=self._stderr, pass_fds=(3, 4), preexec_fn=fds_3_and_4,
                                     start_new_session=True)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buf = b""
        self._id = 0
        self.events = []
        self.deadline = time.monotonic() + BROWSER_TIMEOUT_S

    def _recv(self):
        while b"\0" not in self._buf:
            left = self.deadline - time.monotonic()
            if left <= 0:
                raise Failure(f"chromium did not answer within {BROWSER_TIMEOUT_S} s")
            ready, _, _ = select.select([self._from_browser], [], [], left)
            if ready:
                data = os.read(self._from_browser, 1 << 16)
                if not data:
                    raise Failure(f"chromium closed the protocol pipe (exit {self.proc.poll()})")
                self._buf += data
        msg, self._buf = self._buf.split(b"\0", 1)
        return json.loads(msg)

    def call(self, method, params=None, session=None):
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._to_browser, json.dumps(msg).encode() + b"\0")
        while True:
            reply = self._recv()
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise Failure(f"chromium: {method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method):
        while not any(e.get("method") == method for e in self.events):
            self.events.append(self._recv())

    def close(self):
        try:
            if self.proc.poll() is None:  # ask it to quit, for at most 5 s
                self.deadline = time.monotonic() + 5
                try:
                    self.call("Browser.close")
                    self.proc.wait(max(0.1, self.deadline - time.monotonic()))
                except (Failure, OSError, subprocess.TimeoutExpired):
                    pass
        finally:
            # Whatever is left of the session this browser was started in (its own processes only).
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
            os.close(self._to_browser)
            os.close(self._from_browser)
            self._stderr.close()


def open_in_browser(chromium, page, work):
    """Load page (a file path) in headless Chromium: (DOM html, images, console errors, stderr)."""
    profile = tempfile.mkdtemp(prefix="chromium-profile-", dir=work)
    stderr_path = os.path.join(work, os.path.basename(page) + ".chromium-stderr.txt")
    browser = Browser(chromium, profile, stderr_path)
    try:
        target = browser.call("Target.createTarget", {"url": "about:blank"})
        session = browser.call("Target.attachToTarget",
                               {"targetId": target["targetId"], "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            browser.call(f"{domain}.enable", session=session)
        nav = browser.call("Page.navigate", {"url": "file://" + os.path.abspath(page)}, session=session)
        if nav.get("errorText"):
            raise Failure(f"chromium could not open {page}: {nav['errorText']}")
        browser.wait_event("Page.loadEventFired")
        images = browser.call("Runtime.evaluate", {"expression": IMAGES_JS, "awaitPromise": True,
                                                    "returnByValue": True}, session=session)
        dom = browser.call("Runtime.evaluate", {"expression": "document.documentElement.outerHTML",
                                                 "returnByValue": True}, session=session)
        # Let late messages arrive (none are expected: the page has no script).
        browser.call("Runtime.evaluate", {"expression": "1"}, session=session)
        events = list(browser.events)
    finally:
        browser.close()
    with open(stderr_path, errors="replace") as f:
        stderr = f.read()
    return (get_value(dom), json.loads(get_value(images)), console_errors(events), stderr)


def get_value(result):
    if "exceptionDetails" in result:
        raise Failure(f"evaluation failed in the browser: {result['exceptionDetails']}")
    return result["result"]["value"]


def console_errors(events):
    """The error-level console messages, uncaught exceptions and log entries among the events."""
    errors = []
    for e in events:
        method, p = e.get("method"), e.get("params", {})
        if method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            text = " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
            errors.append(f"console.{p['type']}: {text}")
        elif method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            errors.append(f"uncaught exception: {d.get('exception', {}).get('description') or d.get('text')}")
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            entry = p["entry"]
            errors.append(f"log ({entry.get('source')}): {entry.get('text')} {entry.get('url', '')}".strip())
    return errors


# ---------------------------------------------------------------------------------------------
# The rendered DOM.


class Dom(html.parser.HTMLParser):
    """Tables by id (rows of cell texts), sections by id (their text), images and scripts."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.tables, self.sections, self.images, self.scripts, self.links = {}, {}, [], 0, []
        self._table, self._row, self._cell, self._sections = None, None, None, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "section":
            self._sections.append(a.get("id"))
            self.sections.setdefault(a.get("id"), "")
        elif tag == "table" and a.get("id"):
            self._table = self.tables.setdefault(a["id"], [])
        elif tag == "tr" and self._table is not None:
            self._row = []
            self._table.append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(a)
        elif tag == "script":
            self.scripts += 1
        for key in ("src", "href"):
            if key in a and tag != "img":
                self.links.append((tag, key, a[key]))
        if tag == "link":
            self.links.append((tag, "link", a.get("href", "")))

    def handle_endtag(self, tag):
        if tag == "section" and self._sections:
            self._sections.pop()
        elif tag == "table":
            self._table = self._row = None
        elif tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append(" ".join("".join(self._cell).split()))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        for s in self._sections:
            if s is not None:
                self.sections[s] += data


def numbers(cell):
    """The numbers in a table cell such as '6.6e-12 / 9.0e-14'."""
    return [float(x.replace(",", "")) for x in re.findall(r"[-+]?[\d,]*\.?\d+(?:e[-+]?\d+)?", cell)]


def close(shown, value):
    return math.isclose(shown, value, rel_tol=0.05, abs_tol=6e-4)


def check_page(dom_html, images, errors, out_dir, pointing, approach):
    """Every check on one page; returns the list of problems (empty: the page is good)."""
    problems = []
    dom = Dom()
    dom.feed(dom_html)
    if errors:
        problems += [f"browser error: {e}" for e in errors]
    if dom.scripts:
        problems.append(f"{dom.scripts} <script> element(s): the page must need no JavaScript")
    for tag, key, value in dom.links:
        if not value.startswith("#"):
            problems.append(f"<{tag} {key}={value[:60]!r}>: only in-page links are allowed")
    if re.search(r"url\(|@import|https?://", "".join(re.findall(r"<style>(.*?)</style>", dom_html, re.S))):
        problems.append("the style sheet refers to an external resource")
    for sid in EXPECTED_SECTIONS:
        if sid not in dom.sections:
            problems.append(f"no <section id={sid!r}>")
    for tid in EXPECTED_TABLES:
        if not dom.tables.get(tid):
            problems.append(f"no <table id={tid!r}> with rows")
    for tid in ABSENT_TABLES:
        if tid in dom.tables:
            problems.append(f"<table id={tid!r}> present, but its experiment was not run")
    for sid in NOT_RUN_SECTIONS:
        if "not run" not in dom.sections.get(sid, ""):
            problems.append(f"section {sid!r} does not say 'not run'")

    # The render's row, and Table VI's 6 m row against T's report.json.
    views = {r[0]: r for r in dom.tables.get("views", [])[1:] if r}
    row = views.get("navcam_left")
    if not row or "1024 × 768" not in row or "-0.40" not in row:
        problems.append(f"views table: navcam_left row {row} lacks 1024 × 768 and tilt -0.40")
    vi = dom.tables.get("table-vi", [])
    header = vi[0] if vi else []
    six = [r for r in vi[1:] if len(r) == len(header) and r[1] == "6 m" and r[2] != "not run"]
    if len(six) != 1:
        problems.append(f"table-vi: expected one measured 6 m row, found {len(six)}: {vi}")
    else:
        r = dict(zip(header, six[0]))
        first, second = pointing["first"]["6"], pointing["second"]["6"]
        expect = {"n": [first["n"]],
                  "first, exact": [first["rms_dx_px"], first["rms_dy_px"]],
                  "second, exact": [second["rms_dx_px"], second["rms_dy_px"]],
                  "first, detected": [first["detected"]["rms_dx_px"], first["detected"]["rms_dy_px"]],
                  "paper first": [0.743, 1.243], "paper second": [0.596, 0.844]}
        for col, values in expect.items():
            shown = numbers(r.get(col, ""))
            if len(shown) != len(values) or not all(close(s, v) for s, v in zip(shown, values)):
                problems.append(f"table-vi 6 m, {col!r}: shows {r.get(col)!r}, report.json has {values}")

    # Table I's rows and the approach summary against T's approach/report.json.
    ti = dom.tables.get("table-i", [])
    header = ti[0] if ti else []
    rows = {r[0]: dict(zip(header, r)) for r in ti[1:] if len(r) == len(header)}
    paper = {"Pancam": (22.2, 1.5), "Navcam": (43.7, 3.9), "Hazcam": (203.2, 10.1)}
    for cam, (no_tracking, tracking) in paper.items():
        r = rows.get(cam, {})
        m = approach["table_i"]["no_tracking"][cam.lower()]
        expect = {"mastsim: no tracking": m["measured_no_tracking_3sigma_cm"],
                  "mastsim: start fix": m["measured_start_fix_3sigma_cm"],
                  "paper: no tracking": no_tracking, "paper: ideal tracking": tracking}
        if cam == "Pancam":
            expect["mastsim: with tracking"] = approach["table_i"]["tracking"]["measured_3sigma_cm"]
        for col, value in expect.items():
            shown = numbers(r.get(col, ""))
            if len(shown) != 1 or not math.isclose(shown[0], value, rel_tol=0.01, abs_tol=0.06):
                problems.append(f"table-i {cam}, {col!r}: shows {r.get(col)!r}, expected {value}")
    summary = {r[0]: r for r in dom.tables.get("approach-summary", [])[1:] if r}
    three = [r for k, r in summary.items() if k.startswith("final error, 3σ")]
    want = 100 * approach["summary"]["final_error_3sigma_m"]
    shown = numbers(three[0][1]) if len(three) == 1 and len(three[0]) > 1 else []
    if len(shown) != 1 or not math.isclose(shown[0], want, rel_tol=0.01, abs_tol=0.006):
        problems.append(f"approach-summary: 3σ row {three}, report.json has {want:.3f} cm")

    # Images: data:image/png URIs whose bytes are PNGs, decoded by the browser at their size.
    if len(dom.images) < len(EXPECTED_IMAGES):
        problems.append(f"{len(dom.images)} <img> elements, expected at least {len(EXPECTED_IMAGES)}")
    alts = [i.get("alt", "") for i in dom.images]
    for want in EXPECTED_IMAGES:
        if want not in alts:
            problems.append(f"no image of {want} (alts: {alts})")
    decoded = {i.get("src"): i for i in images}
    for img in dom.images:
        src, name = img.get("src", ""), img.get("alt", "?")
        prefix = "data:image/png;base64,"
        if not src.startswith(prefix):
            problems.append(f"image {name}: src is not a data:image/png;base64 URI ({src[:40]!r})")
            continue
        try:
            data = base64.b64decode(src[len(prefix):], validate=True)
        except ValueError as e:
            problems.append(f"image {name}: base64 does not decode ({e})")
            continue
        if not data.startswith(PNG_SIGNATURE) or data[12:16] != b"IHDR":
            problems.append(f"image {name}: the data is not a PNG")
            continue
        width, height = struct.unpack(">II", data[16:24])
        if name in EXPECTED_IMAGES:
            with open(os.path.join(out_dir, name), "rb") as f:
                if f.read() != data:
                    problems.append(f"image {name}: the embedded bytes differ from {name}")
        b = decoded.get(src)
        if b is None or not b.get("ok"):
            problems.append(f"image {name}: the browser did not decode it ({b and b.get('error')})")
        elif (b["width"], b["height"]) != (width, height):
            problems.append(f"image {name}: decoded {b['width']}×{b['height']}, PNG says {width}×{height}")
    return problems


# ---------------------------------------------------------------------------------------------


def run(cmd, what):
    t = time.monotonic()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=COMMAND_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise Failure(f"{what}: no answer within {COMMAND_TIMEOUT_S} s: {' '.join(cmd)}")
    if p.returncode != 0:
        raise Failure(f"{what} failed (exit {p.returncode}): {' '.join(cmd)}\n{p.stdout}{p.stderr}")
    print(f"  {what}: {time.monotonic() - t:.1f} s", flush=True)
    return p


def find_chromium(given):
    for name in ([given] if given else ["chromium", "chromium-browser"]):
        path = shutil.which(name)
        if path:
            return path
    raise Failure("chromium not found" + (f" ({given})" if given else " on PATH") +
                  ": this test needs a real headless browser; install the Debian package chromium "
                  "(scripts/install-deps.sh lists it: apt-get install --no-install-recommends chromium)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mastsim", required=True, help="the mastsim binary")
    ap.add_argument("--script", required=True, help="scripts/demo_report.py")
    ap.add_argument("--chromium", help="the browser (default: chromium on PATH)")
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder and say where")
    args = ap.parse_args()
    start = time.monotonic()
    try:
        chromium = find_chromium(args.chromium)
    except Failure as e:
        print(f"report_html_test: FAILED: {e}", file=sys.stderr)
        return 1
    work = tempfile.mkdtemp(prefix="mastsim-report-html-")
    ok = False
    try:
        out = os.path.join(work, "T")
        os.makedirs(out)
        print(f"report_html_test: outputs in {out}", flush=True)
        run([args.mastsim, "render", "--camera", "navcam_left", "--pan", "0", "--tilt", "-0.4",
             "--spp", "1", "--out", os.path.join(out, "navcam_left")], "mastsim render")
        run([args.mastsim, "point", "experiment", "--camera", "navcam", "--trials", "2", "--ranges", "6",
             "--spp", "1", "--out", os.path.join(out, "pointing")], "mastsim point experiment")
        run([args.mastsim, "approach", "--trials", "1", "--spp", "1", "--timing", "off",
             "--out", os.path.join(out, "approach")], "mastsim approach")
        p = run([sys.executable, args.script, "--strict", out], "demo_report.py")
        page = os.path.join(out, "report.html")
        if p.stdout.strip() != page or not os.path.isfile(page):
            raise Failure(f"demo_report.py printed {p.stdout.strip()!r}, expected {page}")
        leftovers = [f for f in os.listdir(out) if f.endswith(".tmp")]
        if leftovers:
            raise Failure(f"temporary files left behind: {leftovers}")
        with open(os.path.join(out, "pointing", "report.json")) as f:
            pointing = json.load(f)
        with open(os.path.join(out, "approach", "report.json")) as f:
            approach = json.load(f)

        t = time.monotonic()
        dom, images, errors, stderr = open_in_browser(chromium, page, work)
        print(f"  chromium: {time.monotonic() - t:.1f} s, {len(images)} images decoded, "
              f"{len(errors)} console errors", flush=True)
        problems = check_page(dom, images, errors, out, pointing, approach)
        if problems:
            console = [l for l in stderr.splitlines() if "CONSOLE" in l]
            raise Failure("the report fails in the browser:\n  " + "\n  ".join(problems) +
                          ("\nchromium's console lines on stderr:\n  " + "\n  ".join(console) if console else ""))

        # Self-check: the same checks must catch a console error and an undecodable image.
        with open(page, encoding="utf-8") as f:
            text = f.read()
        # A PNG header with no image data: the bytes pass as a PNG, only a browser finds it broken.
        ihdr = struct.pack(">IIBBBBB", 4, 4, 8, 0, 0, 0, 0)
        broken = PNG_SIGNATURE + struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + \
            struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
        bad = os.path.join(out, "report-self-check.html")
        with open(bad, "w", encoding="utf-8") as f:
            f.write(text.replace("</body>", '<img alt="broken" src="data:image/png;base64,'
                                 + base64.b64encode(broken).decode() + '">'
                                 '<script>console.error("x")</script></body>', 1))
        t = time.monotonic()
        dom, images, errors, stderr = open_in_browser(chromium, bad, work)
        caught = check_page(dom, images, errors, out, pointing, approach)
        print(f"  self-check in chromium: {time.monotonic() - t:.1f} s, caught:\n    " + "\n    ".join(caught),
              flush=True)
        needed = {"console.error: x": any(c == "browser error: console.error: x" for c in caught),
                  "the undecodable image": any(c.startswith("image broken: the browser did not decode")
                                               for c in caught),
                  "the script": any("<script>" in c for c in caught)}
        missed = [k for k, v in needed.items() if not v]
        if missed:
            raise Failure("self-check: the checks missed " + ", ".join(missed) + "; they caught:\n  "
                          + "\n  ".join(caught))
        ok = True
        print(f"report_html_test: OK in {time.monotonic() - start:.1f} s")
        return 0
    except Failure as e:
        print(f"report_html_test: FAILED: {e}", file=sys.stderr)
        return 1
    finally:
        if args.keep or not ok:
            print(f"report_html_test: kept {work}", file=sys.stderr)
        else:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
