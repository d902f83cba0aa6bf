"""``python -m pasmap``: the same as the ``pasmap`` command."""

from __future__ import annotations

import sys

from pasmap.cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in tests
    sys.exit(main())
