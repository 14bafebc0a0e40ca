"""Retake docs/screenshots/*.png: the MLflow UI in headless Chromium.

    make screenshots          # or: python scripts/screenshots.py [--port 5055]

Needs the pipeline's mlflow.db and mlartifacts/ (after ``make run``) and a
Chromium (Debian: ``apt-get install chromium``; else pass --chromium PATH).
Starts its own ``mlflow server`` on --port, shoots, stops it. Nothing here is
needed by the pipeline or the tests.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import socket
import struct
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from urllib.parse import quote, urlparse

import yaml

from contactguard.tracking.runs import landing_url

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "screenshots"
ML = "workflowType=machine_learning"


def chromium(given: str | None) -> str:
    for name in (given, os.environ.get("CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    sys.exit("screenshots: no Chromium found; install it (Debian: apt-get install chromium) or pass --chromium PATH")


def wait_for(url: str, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.5)
    sys.exit(f"screenshots: the MLflow server did not answer {url} in {seconds:.0f} s")


# what the UI keeps in the browser's local storage (key_v<version>: JSON):
# the assistant panel closed, its first-visit opening done, model-training pages
LOCAL_STORAGE = {
    "mlflow.assistant.panelOpen_v1": "false",
    "mlflow.assistant.fab.autoOpenedOnFirstLoad_v1": "true",
    "mlflow.workflowType_v1": '"machine_learning"',
}


TALL = {"mlflow-model.png"}


class DevTools:
    """The few Chrome DevTools Protocol calls needed, over a stdlib websocket
    (no browser download, no extra package)."""

    def __init__(self, ws_url: str) -> None:
        u = urlparse(ws_url)
        self.sock = socket.create_connection((u.hostname, u.port), timeout=60)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET {u.path} HTTP/1.1\r\nHost: {u.hostname}:{u.port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        if b" 101 " not in head.split(b"\r\n")[0]:
            sys.exit(f"screenshots: Chromium refused the DevTools connection: {head[:80]!r}")
        self.next_id = 0

    def _read(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("Chromium closed the DevTools connection")
            buf += chunk
        return buf

    def _send(self, text: str) -> None:
        data = text.encode()
        n = len(data)
        head = bytes([0x81]) + (
            bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n) if n < 65536
            else bytes([0x80 | 127]) + struct.pack(">Q", n)
        )
        mask = os.urandom(4)
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _recv(self) -> dict:
        message = b""
        while True:
            b0, b1 = self._read(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            message += self._read(n)
            if b0 & 0x80:
                return json.loads(message)

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self._send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            reply = self._recv()
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    sys.exit(f"screenshots: {method}: {reply['error']}")
                return reply.get("result", {})


def browser_session(browser: str, profile: str, port: int) -> tuple[subprocess.Popen, DevTools]:
    proc = subprocess.Popen(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--no-first-run",
         f"--user-data-dir={profile}", f"--remote-debugging-port={port}", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while True:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=2) as r:
                pages = [p for p in json.load(r) if p.get("type") == "page"]
            if pages:
                return proc, DevTools(pages[0]["webSocketDebuggerUrl"])
        except OSError:
            pass
        if time.monotonic() > deadline:
            proc.terminate()
            sys.exit("screenshots: Chromium's DevTools did not answer in 60 s")
        time.sleep(0.5)


def shoot_all(browser: str, base: str, shots: dict[str, str], out: Path, size: str, wait_s: float, port: int) -> None:
    width, height = (int(v) for v in size.split(","))
    with tempfile.TemporaryDirectory() as profile:
        proc, dev = browser_session(browser, profile, port)
        try:
            dev.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1, mobile=False)
            dev.call("Page.navigate", url=f"{base}/")
            time.sleep(wait_s / 2)
            for key, value in LOCAL_STORAGE.items():
                dev.call("Runtime.evaluate", expression=f"localStorage.setItem({json.dumps(key)}, {json.dumps(value)})")
            for name, url in shots.items():
                # the registry page lists every version's tags: twice the height shows the aliases
                tall = 2 if name in TALL else 1
                dev.call("Emulation.setDeviceMetricsOverride", width=width, height=height * tall, deviceScaleFactor=1, mobile=False)
                dev.call("Page.navigate", url="about:blank")
                dev.call("Page.navigate", url=url)
                time.sleep(wait_s)
                png = dev.call("Page.captureScreenshot", format="png")["data"]
                (out / name).write_bytes(base64.b64decode(png))
                print(f"{out / name}  <- {url}")
        finally:
            proc.terminate()
            proc.wait(timeout=30)


def pages(base: str, tracking_uri: str, experiment: str, model: str) -> dict[str, str]:
    """Screenshot name -> UI address, found in the store."""
    from mlflow import MlflowClient

    client = MlflowClient(tracking_uri=tracking_uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        sys.exit(f"screenshots: {tracking_uri} has no experiment '{experiment}'; run 'make run' first")
    eid = exp.experiment_id

    def latest(run_filter: str) -> str | None:
        found = client.search_runs([eid], run_filter, order_by=["attributes.start_time DESC"], max_results=1)
        if not found:
            print(f"screenshots: no run matches {run_filter!r} in '{experiment}' (skipped; 'make run' logs it)")
            return None
        return found[0].info.run_id

    champion = client.get_model_version_by_alias(model, "champion") if _has_alias(client, model) else None
    library = (champion.tags or {}).get("library", "xgboost") if champion else "xgboost"
    parent = latest("attributes.run_name LIKE 'evaluate · %'")
    train = latest(f"attributes.run_name = 'train-{library}'")
    evaluate = latest(f"attributes.run_name LIKE 'evaluate-{library}%'")
    tune = latest(f"attributes.run_name = 'tune-{library}'")
    run = f"{base}/#/experiments/{eid}/runs"
    shots = {
        "mlflow-runs.png": landing_url(eid, base),
        "mlflow-train-run.png": train and f"{run}/{train}?{ML}",
        "mlflow-evaluate-figures.png": evaluate and f"{run}/{evaluate}/model-metrics?{ML}",
        "mlflow-evaluate-roc.png": parent and f"{run}/{parent}/artifacts/figures/roc.png?{ML}",
        "mlflow-learning-curves.png": tune and f"{run}/{tune}/model-metrics?{ML}",
        "mlflow-model.png": f"{base}/#/models/{quote(model)}",
    }
    return {name: url for name, url in shots.items() if url}


def _has_alias(client, model: str) -> bool:
    try:
        client.get_model_version_by_alias(model, "champion")
        return True
    except Exception:  # no such model or alias: fall back to xgboost's runs
        return False


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=5055)
    ap.add_argument("--devtools-port", type=int, default=9229, help="Chromium's remote-debugging port")
    ap.add_argument("--chromium")
    ap.add_argument("--size", default="1800,1000", help="window WIDTH,HEIGHT")
    ap.add_argument("--wait-s", type=float, default=20.0, help="seconds a page gets to render (the grouped runs table needs ~15 s on 2 busy cores)")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()

    params = yaml.safe_load((ROOT / "params.yaml").read_text())["mlflow"]
    tracking_uri = os.environ.get("MLFLOW_TRACKING_URI") or params["tracking_uri"]
    if not tracking_uri.startswith("sqlite:///"):
        sys.exit(f"screenshots: expected a sqlite:/// store (params.yaml mlflow.tracking_uri), got {tracking_uri}")
    browser = chromium(args.chromium)
    base = f"http://127.0.0.1:{args.port}"
    args.out.mkdir(parents=True, exist_ok=True)
    server = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", tracking_uri,
         "--host", "127.0.0.1", "--port", str(args.port), "--workers", "1"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    try:
        wait_for(f"{base}/health", 90)
        shots = pages(base, tracking_uri, params["experiment"], params["registered_model"])
        shoot_all(browser, base, shots, args.out, args.size, args.wait_s, args.devtools_port)
    finally:
        server.terminate()
        server.wait(timeout=30)


if __name__ == "__main__":
    main()
