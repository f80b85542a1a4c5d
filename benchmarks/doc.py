"""Write one generated section of ``docs/benchmarks.md`` (shared by every benchmark)."""

from __future__ import annotations

import os


def write_section(path: str, block: str, section: str, script: str) -> None:
    """Put ``block`` between ``script``'s markers under the heading ``section``.

    The hand-written text and the other scripts' sections are left alone; the section
    (heading and markers) is appended if missing.
    """
    begin, end = f"<!-- {script}: begin -->", f"<!-- {script}: end -->"
    text = "# Benchmarks\n"
    if os.path.exists(path):
        with open(path) as f:
            text = f.read()
    generated = f"{begin}\n{block}{end}"
    if begin in text and end in text:
        text = text[: text.index(begin)] + generated + text[text.index(end) + len(end) :]
    else:
        text = text.rstrip("\n") + f"\n\n{section}\n\n{generated}\n"
    with open(path, "w") as f:
        f.write(text)


def publish(lines: list[str], path: str | None, section: str, script: str) -> str:
    """Join a benchmark's report ``lines``, print the block and, with ``path``, write it
    as ``script``'s section of that page (:func:`write_section`); returns the block."""
    block = "\n".join(lines) + "\n"
    print()
    print(block)
    if path:
        write_section(path, block, section, script)
    return block
