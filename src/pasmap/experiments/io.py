"""Writing results: JSON (deterministic, sorted keys) and Markdown tables, into a user's --out."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError

__all__ = ["ensure_out_dir", "markdown_table", "report_written", "write_json"]

#: How far a file's modification time may lag the clock it is compared with [s].
_CLOCK_SLACK_S = 0.05


def ensure_out_dir(path: str | Path) -> Path:
    """Create the output folder (parents too); a clear error if it cannot be written."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PasmapError(f"cannot create output folder {out}: {error.strerror}") from error
    if not out.is_dir():
        raise PasmapError(f"output path {out} exists and is not a folder")
    return out


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return None if math.isnan(value) or math.isinf(value) else value
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _clean(value.item())
    return value


def write_json(path: Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` as indented JSON with sorted keys; NaN/inf become null."""
    path.write_text(json.dumps(_clean(payload), indent=2, sort_keys=True) + "\n", encoding="utf-8")


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def report_written(out_dir: str | Path, since_s: float | None = None) -> str:
    """Print the line every writing command ends with, on stderr, and return it.

    ``pasmap: results written to /absolute/out (config.json, figures/, table1.json)``: the absolute
    folder and the entries in it written since ``since_s`` (a folder's name ends with ``/``).

    Parameters
    ----------
    out_dir : path-like
        The folder the command wrote into.
    since_s : float, optional
        POSIX time the command started; by default the start of this process.
    """
    out = Path(out_dir).absolute()
    if since_s is None:
        import psutil

        since_s = psutil.Process().create_time()
    # File times come from a coarse kernel clock: allow it to lag the start by a little.
    newer = since_s - _CLOCK_SLACK_S
    names = (
        sorted(
            entry.name + ("/" if entry.is_dir() else "") for entry in out.iterdir() if entry.stat().st_mtime >= newer
        )
        if out.is_dir()
        else []
    )
    line = f"pasmap: results written to {out} ({', '.join(names)})"
    print(line, file=sys.stderr)
    return line
