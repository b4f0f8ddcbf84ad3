#!/usr/bin/env python3
"""Idle benchmark: the CPU an untouched posing window uses, as a share of one core, measured
from /proc over ``--seconds`` after ``--settle`` seconds of start-up (all of its threads, the
software rasteriser's included), with nothing happening and with a clip playing.

    python benchmarks/idle.py [--settle 8] [--seconds 10]

Needs a display: it starts its own Xvfb when DISPLAY is unset.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PLAYING = """
import sys
from blendatten_app.gui import window
from blendatten_core.resources import default_model

host = window.WindowHost(default_model(), interactive=False)
host.app.action_new_clip()
host.app.action_play()
while host.open:
    host.frame()
    host.idle()
"""


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def share_of_a_core(command: list[str], env: dict, settle: float, seconds: float) -> float:
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        time.sleep(settle)
        if process.poll() is not None:
            raise SystemExit(f"the window exited early: {' '.join(command)}")
        before, start = cpu_seconds(process.pid), time.monotonic()
        time.sleep(seconds)
        used = cpu_seconds(process.pid) - before
        return 100.0 * used / (time.monotonic() - start)
    finally:
        process.terminate()
        process.wait(timeout=10)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settle", type=float, default=8.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    env = dict(os.environ)
    server = None
    if not env.get("DISPLAY"):
        if shutil.which("Xvfb") is None:
            raise SystemExit("no DISPLAY and no Xvfb to start one")
        server = subprocess.Popen(["Xvfb", ":93", "-screen", "0", "1280x1024x24"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
        env["DISPLAY"] = ":93"
        time.sleep(1.0)
    try:
        with tempfile.TemporaryDirectory() as state:
            env["BLENDATTEN_STATE_DIR"] = state  # no autosaves of other runs offered
            untouched = share_of_a_core([sys.executable, "-m", "blendatten_app.cli"], env,
                                        args.settle, args.seconds)  # fmt: skip
            playing = share_of_a_core([sys.executable, "-c", PLAYING], env, args.settle,
                                      args.seconds)  # fmt: skip
    finally:
        if server is not None:
            server.terminate()
    print(f"# the posing window on the embedded face, {os.cpu_count()} cores; CPU over "
          f"{args.seconds:g} s after {args.settle:g} s, % of one core")  # fmt: skip
    print(f"{'untouched':<12}{untouched:>8.1f}")
    print(f"{'playing':<12}{playing:>8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
