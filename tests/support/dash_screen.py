"""Reading a rendered dashboard back: its text, and the styles of the parts that hold a string."""

from __future__ import annotations

import io

from rich.console import Console

from bench.dashboard import render


def screen(snap, width, height, **kw) -> str:
    """The text of :func:`bench.dashboard.render` of ``snap`` at ``width`` × ``height``."""
    console = Console(record=True, width=width, height=height, file=io.StringIO(), color_system=None)
    console.print(render(snap, width, height, **kw))
    return console.export_text()


def styles_of(renderable, needle: str, width: int = 80) -> list:
    """Styles of the segments whose text contains ``needle``."""
    console = Console(width=width, file=io.StringIO(), color_system="truecolor", force_terminal=True)
    found = []
    for line in console.render_lines(renderable, console.options.update(width=width)):
        for seg in line:
            if needle in seg.text and seg.style is not None:
                found.append(seg.style)
    return found
