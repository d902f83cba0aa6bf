"""pasmap: people as sensors for imputing occluded maps (Afolabi et al., IROS 2018).

Public names are re-exported here; importing the package has no side effects.
"""

from pasmap.errors import DataFormatError, PasmapError

__all__ = ["DataFormatError", "PasmapError", "__version__"]
__version__ = "0.1.0"
