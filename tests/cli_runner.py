"""Run the blendatten command the way a user does: a separate process, arguments as strings."""

import subprocess
import sys


def run(*args, cwd=None, env=None, timeout=300):
    return subprocess.run(
        [sys.executable, "-m", "blendatten_core.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=timeout,
    )
