"""Writing a benchmark's table into its document, between the document's two markers."""

from __future__ import annotations

from pathlib import Path


def write_between(doc: Path, start: str, end: str, text: str) -> None:
    """Replace what stands between the lines ``start`` and ``end`` of ``doc`` by ``text``."""
    head, rest = doc.read_text().split(start)
    _, tail = rest.split(end)
    doc.write_text(f"{head}{start}\n{text}{end}{tail}")
