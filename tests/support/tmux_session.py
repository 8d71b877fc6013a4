"""A private tmux server running one command at a fixed size, read back with ``capture-pane``
(the dashboard tests look at the screen as a person does: text, not pixels)."""

from __future__ import annotations

import pathlib
import subprocess
import time
import uuid
from collections.abc import Callable

ROOT = pathlib.Path(__file__).resolve().parents[2]


class Tmux:
    """A private tmux server (its own socket: other tmux users are never touched) running one
    command in a detached window of a fixed size."""

    def __init__(self, cmd: str, width: int, height: int, cwd: str | pathlib.Path = ROOT) -> None:
        # (the command should unset COLUMNS/LINES: a tmux server started from pytest hands its
        # windows COLUMNS=80 LINES=24, which rich would take over the real window size)
        self.socket = f"benchdash-{uuid.uuid4().hex[:8]}"
        self.run("new-session", "-d", "-s", "dash", "-x", str(width), "-y", str(height), "-c", str(cwd), cmd)
        self.run("set-option", "-t", "dash", "window-size", "manual")
        self.run("resize-window", "-t", "dash", "-x", str(width), "-y", str(height))

    def run(self, *args: str) -> str:
        return subprocess.run(["tmux", "-L", self.socket, *args], capture_output=True, text=True, check=True).stdout

    def keys(self, *keys: str) -> None:
        """Send keys as tmux names them ("/", "Enter", "Tab", "Escape", "PageDown" …)."""
        self.run("send-keys", "-t", "dash", *keys)

    def capture(self) -> str:
        return self.run("capture-pane", "-p", "-t", "dash")

    def wait_for(self, pred: Callable[[str], bool], timeout_s: float = 30.0) -> str:
        """:func:`wait_for` on this window."""
        return wait_for(self, pred, timeout_s)

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True)


def wait_for(tmux: Tmux, pred: Callable[[str], bool], timeout_s: float = 30.0) -> str:
    """Capture the pane until ``pred`` holds for its text (generous: the suite may share the CPU)."""
    deadline = time.monotonic() + timeout_s
    text = ""
    while time.monotonic() < deadline:
        try:
            text = tmux.capture()
        except subprocess.CalledProcessError:  # the command ended and the server with it
            break
        if pred(text):
            return text
        time.sleep(0.2)
    raise AssertionError(f"screen never matched; last screen:\n{text}")


def wait_for_file(path: pathlib.Path, timeout_s: float = 30.0) -> str:
    """The text of ``path`` once it exists (the command's exit status, written by the shell)."""
    deadline = time.monotonic() + timeout_s
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    return path.read_text().strip()
