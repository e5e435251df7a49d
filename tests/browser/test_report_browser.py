"""The HTML reports in a real headless browser (Debian's Chromium, driven over the Chrome
DevTools protocol with a websocket).

Loads the reference breaker's report (its nominal closing, with the bundled analyser
spec)
and a small sweep study's report, and checks: no console error, exception or failed
load; no request leaves the file (the report needs no network); every plotly figure
rendered an SVG; the drawings are there; the animation advances after *play* (the
bodies and the cursor on the travel curve move) and holds after *pause*.  Screenshots
are kept under ``test-artifacts/browser/`` (or ``$TOGGLEDYN_ARTIFACTS``).

In CI (``CI`` set) a missing Chromium is a failure, never a skip.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = Path("/usr/bin/chromium")
ROOT = Path(__file__).resolve().parents[2]

if not CHROMIUM.exists() and not os.environ.get("CI"):
    pytest.skip("Chromium is not installed (/usr/bin/chromium; .ci/run installs it)",
                allow_module_level=True)

websocket = pytest.importorskip("websocket") if not os.environ.get("CI") else __import__(
    "websocket")


class Browser:
    """One headless Chromium page over the DevTools protocol: commands and the events
    (console messages, exceptions, log entries, requests) seen since."""

    def __init__(self, profile: Path) -> None:
        self.proc = subprocess.Popen(
            [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--disable-extensions", "--remote-allow-origins=*",
             "--remote-debugging-port=0", f"--user-data-dir={profile}",
             "--window-size=1280,1000", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("Chromium did not start its DevTools endpoint")
            time.sleep(0.05)
        port = port_file.read_text().split()[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as f:
            pages = [t for t in json.load(f) if t["type"] == "page"]
        self.ws = websocket.create_connection(pages[0]["webSocketDebuggerUrl"], timeout=30,
                                              suppress_origin=True)
        self.n = 0
        self.events: list[dict[str, Any]] = []
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        self.call("Emulation.setDeviceMetricsOverride", width=1280, height=1000,
                  deviceScaleFactor=1, mobile=False)

    def call(self, method: str, **params: Any) -> dict[str, Any]:
        self.n += 1
        self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.n:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)

    def js(self, expression: str) -> Any:
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True,
                      awaitPromise=True)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 30.0) -> Any:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            v = self.js(expression)
            if v:
                return v
            time.sleep(0.1)
        raise AssertionError(f"timed out waiting for {expression}")

    def open(self, path: Path) -> None:
        self.events.clear()
        self.call("Page.navigate", url=path.as_uri())
        self.wait_for("document.readyState === 'complete'")

    def screenshot(self, path: Path) -> None:
        import base64

        h = int(self.js("document.documentElement.scrollHeight"))
        self.call("Emulation.setDeviceMetricsOverride", width=1280, height=min(h, 12000),
                  deviceScaleFactor=1, mobile=False)
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.write_bytes(base64.b64decode(data))
        self.call("Emulation.setDeviceMetricsOverride", width=1280, height=1000,
                  deviceScaleFactor=1, mobile=False)

    def problems(self) -> list[str]:
        """Console errors and warnings, uncaught exceptions, error log entries and any
        request for something that is not in the file itself."""
        out = []
        for e in self.events:
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled" and p["type"] in ("error", "warning", "assert"):
                out.append(f"console.{p['type']}: "
                           + " ".join(str(a.get("value", a.get("description"))) for a in p["args"]))
            elif m == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                out.append(f"exception: {d.get('exception', {}).get('description')} "
                           f"{d.get('text')}")
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"log: {p['entry']['text']}")
            elif m == "Network.requestWillBeSent":
                url = p["request"]["url"]
                if not url.startswith(("file://", "data:", "about:", "blob:")):
                    out.append(f"network request: {url}")
            elif m == "Network.loadingFailed":
                out.append(f"failed to load: {p.get('errorText')}")
        return out

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.call("Browser.close")
        with contextlib.suppress(Exception):
            self.ws.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Browser]:
    b = Browser(tmp_path_factory.mktemp("chromium-profile"))
    try:
        yield b
    finally:
        b.close()


@pytest.fixture(scope="module")
def artifacts() -> Path:
    d = Path(os.environ.get("TOGGLEDYN_ARTIFACTS", ROOT / "test-artifacts")) / "browser"
    d.mkdir(parents=True, exist_ok=True)
    return d


def _main(argv: list[str]) -> str:
    from toggledyn.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(argv) == 0
    return out.getvalue()


def _check_page(browser: Browser, n_plots: int, n_drawings: int) -> dict[str, Any]:
    browser.wait_for("window.toggledynReport && "
                     "toggledynReport.plotsRendered === toggledynReport.plots")
    state = browser.js("""(() => {
        const plots = [...document.querySelectorAll('.td-plot')];
        return {plots: plots.length,
                withSvg: plots.filter(d => d.querySelector('svg.main-svg')).length,
                drawn: plots.filter(d => d.querySelectorAll('svg.main-svg path, svg.main-svg rect')
                                     .length > 3).length,
                drawings: [...document.querySelectorAll('.td-drawing svg')]
                    .filter(s => s.querySelectorAll('path, line, polygon, use').length > 10).length,
                errors: window.toggledynReport.errors};
    })()""")
    assert state["errors"] == []
    assert state["plots"] == n_plots
    assert state["withSvg"] == n_plots
    assert state["drawn"] == n_plots
    assert state["drawings"] == n_drawings
    return state


@pytest.mark.usefixtures("reuse_nominal_breaker_close")
def test_breaker_report_in_chromium(browser: Browser, artifacts: Path,
                                    tmp_path: Path) -> None:
    report = tmp_path / "vacuum-breaker.html"
    out = _main(["report", "vacuum-breaker", "--operation", "close", "--spec", "vacuum-breaker",
                 "-o", str(report)])
    assert "analyser   close: PASS" in out
    browser.open(report)
    # travel, speed, energy and the ledger's Sankey; the model drawn and the start pose
    _check_page(browser, n_plots=4, n_drawings=2)
    assert browser.js("document.querySelector('.td-verdict').dataset.verdict") == "PASS"
    # one row per window of the bundled spec's closing: 12 quantities and 1 speed
    assert browser.js("document.querySelector('table.td-analyser').tBodies[0].rows.length") == 13
    assert "not run" in browser.js("document.querySelector('.td-validation').textContent")
    anim = "document.querySelector('.td-anim')"
    assert browser.js(f"{anim}.dataset.frame") == "0"
    shapes = (f"[...{anim}.querySelectorAll('.td-anim-svg polygon, .td-anim-svg polyline')]"
              ".map(e => e.getAttribute('points')).join('|')")
    first = browser.js(shapes)
    cursor = f"{anim}.querySelector('.td-anim-travel line').getAttribute('x1')"
    cursor0 = float(browser.js(cursor))
    counter0 = browser.js(f"{anim}.querySelector('.td-counter').textContent")
    browser.js(f"{anim}.querySelector('.td-play').click()")
    browser.wait_for(f"parseInt({anim}.dataset.frame, 10) >= 10", timeout=20)
    browser.js(f"{anim}.querySelector('.td-play').click()")  # pause
    held = browser.js(f"{anim}.dataset.frame")
    time.sleep(0.3)
    assert browser.js(f"{anim}.dataset.frame") == held
    assert browser.js(f"{anim}.querySelector('.td-counter').textContent") != counter0
    assert browser.js(shapes) != first  # the bodies moved
    assert float(browser.js(cursor)) > cursor0  # and the cursor on the travel curve
    browser.screenshot(artifacts / "vacuum-breaker-report.png")
    assert browser.problems() == []


STUDY = """\
kind = "sweep"
name = "tiny-sweep <b>&"
model = "fourbar-toggle"
responses = ["closed", "t_final_s", "energy_released_J"]
[simulation]
friction = "off"
[[variables]]
path = "springs.drive.stiffness"
lower = "0.4 kN/m"
upper = "0.6 kN/m"
n = 3
unit = "kN/m"
"""


def test_study_report_in_chromium(browser: Browser, artifacts: Path, tmp_path: Path) -> None:
    study = tmp_path / "tiny.toml"
    study.write_text(STUDY, encoding="utf-8")
    report = tmp_path / "tiny.html"
    _main(["study", str(study), "--workers", "1", "--quiet", "--report", str(report)])
    text = report.read_text(encoding="utf-8")
    assert "tiny-sweep <b>&" not in text
    browser.open(report)
    _check_page(browser, n_plots=3, n_drawings=1)  # one curve per response; the base design
    assert browser.js("document.querySelectorAll('table.td-designs tbody tr').length") == 3
    assert browser.js("document.title") == "toggledyn study report: tiny-sweep <b>&"
    browser.screenshot(artifacts / "study-report.png")
    assert browser.problems() == []
    assert shutil.which(str(CHROMIUM)) is not None
