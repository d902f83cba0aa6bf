"""Case 2 on JAAD: landmark maps from the camera car's actions (paper Section IV, Table II, Fig. 8).

One module per job, each importing only those above it in this list (no circle):

- :mod:`~pasmap.experiments.landmarks.results`: shared result types and constants, and the figure
  data's files (the plots' input);
- :mod:`~pasmap.experiments.landmarks.config`: :class:`LandmarkConfig` and the samples;
- :mod:`~pasmap.experiments.landmarks.models`: driver models, posteriors, scores, summaries;
- :mod:`~pasmap.experiments.landmarks.report`: ``table2.json`` content and Markdown;
- :mod:`~pasmap.experiments.landmarks.runner`: :func:`run_landmarks` and the command line;
- :mod:`~pasmap.experiments.landmarks.plots`: the figures (matplotlib; imported only when drawing).
"""

from pasmap.experiments.landmarks.config import (
    CONTEXT_MODES,
    SAMPLE_SELECTIONS,
    SELECTION_CRITERIA,
    LandmarkConfig,
    LandmarkSamples,
    extract_samples,
)
from pasmap.experiments.landmarks.results import ACTIONS, CONTEXT_NAMES, PAPER_TABLE2
from pasmap.experiments.landmarks.runner import run_from_args, run_landmarks

__all__ = [
    "ACTIONS",
    "CONTEXT_MODES",
    "CONTEXT_NAMES",
    "PAPER_TABLE2",
    "SAMPLE_SELECTIONS",
    "SELECTION_CRITERIA",
    "LandmarkConfig",
    "LandmarkSamples",
    "extract_samples",
    "run_from_args",
    "run_landmarks",
]
