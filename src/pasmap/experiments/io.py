"""Writing results: JSON (deterministic, sorted keys) and Markdown tables, into a user's --out."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from pasmap.errors import PasmapError

__all__ = ["ensure_out_dir", "markdown_table", "write_json"]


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
