"""Writing output folders all at once: files are made in a hidden staging folder
beside the target and moved in only when every one of them is complete, so a
failed or interrupted command leaves nothing half-written."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any


class OutputError(OSError):
    """The output folder cannot be used (the message names it)."""


@contextlib.contextmanager
def staged_output(out_dir: str | Path) -> Iterator[Path]:
    """Yield a staging folder; on success move its contents into ``out_dir``.

    Existing files of the same name in ``out_dir`` are replaced; others are kept.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {out} exists and is not a folder")
    blocking = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
    if blocking is not None:
        raise OutputError(f"--out {out}: {blocking} is a file, not a folder")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write there ({exc.strerror})") from None
    try:
        yield stage
        out.mkdir(exist_ok=True)
        items = list(stage.iterdir())
        for item in items:
            target = out / item.name
            if target.exists() and target.is_dir() != item.is_dir():
                kind = "a folder" if target.is_dir() else "a file"
                raise OutputError(f"--out {out}: {item.name} is already there as {kind}")
        for item in items:
            target = out / item.name
            if target.is_dir() and item.is_dir():
                shutil.rmtree(target)
            os.replace(item, target)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


NON_FINITE_KEY = "non_finite"
"""Key of :func:`json_document`'s flag: the dotted names of the values written as null."""


def _finite(value: Any, path: str, found: list[str]) -> Any:
    if isinstance(value, Mapping):
        return {k: _finite(v, f"{path}{k}.", found) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v, f"{path[:-1]}[{i}].", found) for i, v in enumerate(value)]
    if isinstance(value, float) and not math.isfinite(value):
        found.append(path[:-1])
        return None
    return value


def non_finite_keys(data: Mapping[str, Any]) -> list[str]:
    """Dotted names of the non-finite numbers in ``data`` (nested mappings and lists)."""
    found: list[str] = []
    _finite(data, "", found)
    return found


def json_document(data: Mapping[str, Any]) -> str:
    """``data`` as strict JSON text: a non-finite number becomes ``null``, flagged.

    JSON has no NaN or infinity (Python would write ``NaN``/``Infinity``, which
    other readers refuse). Each such value is written as ``null`` and its dotted
    name listed under :data:`NON_FINITE_KEY` (always present, empty when all
    numbers are finite), so a null that means "overflowed" is not mistaken for
    "not applicable".
    """
    found: list[str] = []
    clean = _finite(data, "", found)
    clean[NON_FINITE_KEY] = found
    return json.dumps(clean, indent=2, allow_nan=False) + "\n"
