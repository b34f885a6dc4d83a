"""Headless screenshot of a page of `hilma ui` (MLflow 3.18's web app), as a researcher's browser shows it after
its first visit: the sidebar switch on "Machine learning" and the MLflow Assistant panel (opened by itself on a
browser's first load) closed. Plain `chromium --headless --screenshot` starts from a fresh profile each time,
so the assistant covers a quarter of the page; this drives the same chromium over its DevTools protocol instead.

    python docs/img/mlflow_screenshot.py URL OUT.png [--size 1600x1800] [--collapse Visualizations]

`--collapse SECTION` folds a section of the compare page (its title) before the shot. Needs `chromium` and the
`websockets` package.
"""

from __future__ import annotations

import argparse
import base64
import itertools
import json
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request

# MLflow's localStorage keys (its useLocalStorage hook stores KEY_v1 = JSON value)
STORAGE = {"mlflow.workflowType_v1": "machine_learning", "mlflow.assistant.panelOpen_v1": False,
           "mlflow.assistant.fab.autoOpenedOnFirstLoad_v1": True}


# Clicks the close button of the MLflow Assistant panel if it is open; whether it was.
CLOSE_ASSISTANT = """(() => {
  for (const b of document.querySelectorAll('button[aria-label]')) {
    if (!/close/i.test(b.getAttribute('aria-label'))) continue;
    let p = b;
    for (let i = 0; i < 6 && p; i++, p = p.parentElement) {
      if (p.innerText && p.innerText.includes('MLflow Assistant')) { b.click(); return true; }
    }
  }
  return false;
})()"""


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Page:
    def __init__(self, ws):
        self.ws, self.ids = ws, itertools.count(1)

    def call(self, method: str, **params):
        i = next(self.ids)
        self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == i:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def js(self, expression: str):
        out = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return out.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout_s: float) -> bool:
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            if self.js(expression):
                return True
            time.sleep(0.25)
        return False


def shoot(url: str, out: str, width: int, height: int, collapse: list[str], settle_s: float) -> None:
    from websockets.sync.client import connect

    browser = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if browser is None:
        sys.exit("no chromium: apt-get install -y chromium")
    port = _free_port()
    with tempfile.TemporaryDirectory() as profile:
        proc = subprocess.Popen([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                                 f"--remote-debugging-port={port}", "--remote-allow-origins=*",
                                 f"--user-data-dir={profile}", f"--window-size={width},{height}", "about:blank"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.time() + 30
            while True:
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                        targets = [t for t in json.load(r) if t.get("type") == "page"]
                    if targets:
                        break
                except OSError:
                    pass
                if time.time() > deadline:
                    sys.exit("chromium did not open its DevTools port")
                time.sleep(0.2)
            with connect(targets[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=10) as ws:
                page = Page(ws)
                page.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                          mobile=False)
                # before any of the app's scripts, on every page load: the browser's state after a first visit
                page.call("Page.addScriptToEvaluateOnNewDocument", source=";".join(
                    f"localStorage.setItem({json.dumps(k)}, {json.dumps(json.dumps(v))})" for k, v in STORAGE.items()))
                for attempt in range(3):  # the assistant's panel opens by itself on a first load even so: close
                    page.call("Page.navigate", url=url)  # it as a user would and load the page again (the tables
                    page.wait_for("document.readyState === 'complete'", 30)  # size themselves without it)
                    page.wait_for("document.body.innerText.includes('Run ID') || "
                                  "document.body.innerText.includes('matching run')", 60)
                    time.sleep(settle_s)  # charts and tables finish rendering
                    if not page.js(CLOSE_ASSISTANT) or attempt == 2:
                        break
                    page.call("Page.navigate", url="about:blank")
                    time.sleep(0.5)
                for title in collapse:
                    clicked = page.js(
                        "(() => { const t = " + json.dumps(title) + "; for (const el of document.querySelectorAll("
                        "'button, [role=button], h1, h2, h3, h4, span, div')) { if (el.children.length <= 2 && "
                        "el.textContent.trim() === t) { (el.closest('[role=button], button') || el).click(); "
                        "return true; } } return false; })()")
                    if not clicked:
                        print(f"no section titled {title!r} on the page", file=sys.stderr)
                time.sleep(1.0)
                png = page.call("Page.captureScreenshot", format="png")["data"]
                with open(out, "wb") as f:
                    f.write(base64.b64decode(png))
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
    print(f"{out}: {width}x{height} of {url}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--size", default="1600x1000", help="WIDTHxHEIGHT (default 1600x1000)")
    ap.add_argument("--collapse", action="append", default=[], help="fold this section first (repeatable)")
    ap.add_argument("--settle", type=float, default=3.0, help="seconds to let the page render")
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.lower().split("x"))
    shoot(args.url, args.out, w, h, args.collapse, args.settle)


if __name__ == "__main__":
    main()
