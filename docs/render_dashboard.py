"""Draw a screenshot of TensorBoard's dashboard for one training run (docs/_static/dashboard*.png).

It starts ``tensorboard --logdir <run>/tb`` on a free local port, waits until the server answers, points headless
Chromium at ``--page`` (``scalars``: the scalar page filtered by ``--tags``, a regular expression over tag names;
``custom_scalars``: the run's Custom Scalars layout, the dashboard's first tab), saves the screenshot and stops the
server. It needs the ``tensorboard`` package and a ``chromium`` (or ``google-chrome``) binary on the PATH.

    python docs/render_dashboard.py outputs/learning_check --out docs/_static/dashboard.png
    python docs/render_dashboard.py outputs/smoke/seed0 --page custom_scalars --size 1600,1750 \
        --out docs/_static/dashboard_custom_scalars.png
"""

from __future__ import annotations

import argparse
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
import urllib.request
from pathlib import Path

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(url: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as response:
                if response.status == 200:
                    return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise TimeoutError(f"TensorBoard did not answer at {url} within {timeout:.0f} s")
        time.sleep(0.5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a run directory (its tb/ folder holds the event files)")
    parser.add_argument("--out", type=Path, default=Path("docs/_static/dashboard.png"))
    parser.add_argument("--tags", default="train/|curiosity/|eval/unlearned$", help="regex over the tags shown")
    parser.add_argument("--size", default="1600,1100", help="window size W,H in pixels")
    parser.add_argument("--page", choices=("scalars", "custom_scalars"), default="scalars", help="which tab")
    parser.add_argument("--wait-ms", type=int, default=60000, help="virtual time Chromium gives the page to draw")
    args = parser.parse_args()
    logdir = args.run / "tb" if (args.run / "tb").is_dir() else args.run
    if not any(logdir.rglob("events.out.tfevents*")):
        sys.exit(f"no TensorBoard event files under {str(logdir)!r}")
    browser = next((b for b in BROWSERS if shutil.which(b)), None)
    if browser is None:
        sys.exit(f"no headless browser found: install one of {', '.join(BROWSERS)}")

    port = free_port()
    server = subprocess.Popen(
        # a relative logdir from its parent folder: TensorBoard shows the logdir's path, which would otherwise be local
        [sys.executable, "-m", "tensorboard.main", "--logdir", logdir.name, "--port", str(port), "--host", "127.0.0.1"],
        cwd=logdir.resolve().parent,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        wait_for(base + "/data/logdir", timeout=60)
        url = f"{base}/#scalars&" + urllib.parse.urlencode({"tagFilter": args.tags, "_smoothingWeight": 0.6})
        if args.page == "custom_scalars":
            url = f"{base}/#custom_scalars"
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory() as profile:
            subprocess.run(
                [
                    browser,
                    "--headless=new",
                    "--no-sandbox",
                    "--disable-gpu",
                    # this closed network refuses Chromium's background connections, many at a time
                    "--disable-quic",
                    "--no-first-run",
                    "--disable-background-networking",
                    "--disable-component-update",
                    "--disable-sync",
                    "--run-all-compositor-stages-before-draw",
                    "--hide-scrollbars",
                    f"--user-data-dir={profile}",
                    f"--window-size={args.size}",
                    f"--virtual-time-budget={args.wait_ms}",
                    f"--screenshot={args.out.resolve()}",
                    url,
                ],
                check=True,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                timeout=180,
            )
    finally:
        server.terminate()
        server.wait(timeout=30)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
