"""Interrupting a CLI command the way a terminal does (shared by the verify and simulate tests)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time


def default_sigint() -> None:
    """``preexec_fn`` of an interrupted child: SIGINT back to its default action. A command started
    by a shell in the background inherits SIGINT ignored, and Python then never raises
    ``KeyboardInterrupt`` in it (the test would wait for the command to end)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def interrupt_after(argv: list[str], seconds: float = 0.0, line: str | None = None) -> tuple[int, float, str]:
    """Run ``uqh-empc ARGV`` in its own session, send SIGINT to its process group once it has written a
    stderr line containing ``line`` (a sign that it is at work; else after ``seconds``), while it still
    runs, and return ``(exit status, seconds from the signal to the exit, stderr)``."""
    proc = subprocess.Popen([sys.executable, "-m", "uqh_empc.cli", *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True, preexec_fn=default_sigint)  # fmt: skip
    seen: list[str] = []
    if line is not None:
        for text in iter(proc.stderr.readline, b""):
            seen.append(text.decode(errors="replace"))
            if line in seen[-1]:
                break
    time.sleep(seconds)
    assert proc.poll() is None, f"the command ended before it could be interrupted: {''.join(seen)}"
    signalled = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=60)
    return proc.returncode, time.monotonic() - signalled, "".join(seen) + proc.stderr.read().decode(errors="replace")
