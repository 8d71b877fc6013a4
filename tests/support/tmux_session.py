"""A command in a private tmux server of a fixed size, for tests that look at a terminal UI."""

from __future__ import annotations

import subprocess
import time
import uuid
from collections.abc import Callable


class TmuxSession:
    """One command in a detached window of a private tmux server (its own socket, so no other
    tmux user is touched); the window has ``width`` × ``height`` cells."""

    def __init__(self, cmd: str, width: int = 100, height: int = 30, cwd: str | None = None) -> None:
        self.socket = f"benchtest-{uuid.uuid4().hex[:8]}"
        args = ["new-session", "-d", "-s", "t", "-x", str(width), "-y", str(height)]
        if cwd:
            args += ["-c", cwd]
        self.run(*args, cmd)

    def run(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True, text=True, check=True).stdout

    def capture(self) -> str:
        return self.run("capture-pane", "-p", "-t", "t")

    def wait_for(self, pred: Callable[[str], bool], timeout_s: float = 30.0) -> str:
        """The screen once ``pred`` holds for it. :raises AssertionError: it never did (shows the last screen)."""
        deadline = time.monotonic() + timeout_s
        text = ""
        while time.monotonic() < deadline:
            try:
                text = self.capture()
            except subprocess.CalledProcessError:  # the command ended and the server with it
                break
            if pred(text):
                return text
            time.sleep(0.2)
        raise AssertionError(f"screen never matched; last screen:\n{text}")

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True)
