"""The names and defaults that ``pasmap``'s options offer, importable without numerical code.

The command-line parser reads only this module and :mod:`pasmap.experiments.argtypes`, so that
``pasmap --help`` and an argument error never import NumPy, scikit-learn, SciPy, matplotlib or
Dask. The experiments define these names where they use them; ``tests/test_cli_startup.py``
checks that every tuple here equals its experiment's own, so the two cannot drift apart.
"""

from __future__ import annotations

__all__ = [
    "DRIVING_DEFAULT_TRIALS",
    "DRIVING_QUICK_TRIALS",
    "DUT_BEST_CANDIDATES",
    "DUT_MAX_BOOTSTRAP",
    "DUT_PLACEMENTS",
    "FETCH_TIMEOUT_S",
    "FIT_MODEL_KINDS",
    "LANDMARK_SAMPLE_SELECTIONS",
    "LANDMARK_SELECTION_CRITERIA",
    "ONLINE_DEFAULTS",
    "PLOT_STUDIES",
    "SENSOR_MODEL_FAMILIES",
    "SENSOR_MODEL_REFERENCE",
    "SENSOR_MODEL_TARGETS",
]

#: ``reproduce sensor-models --families``: the families compared (``pasmap.variants.FAMILIES``).
SENSOR_MODEL_FAMILIES: tuple[str, ...] = ("distance_only", "kmeans", "gmm", "mlp", "approach", "approach_mlp")
#: The family every comparison needs (``sensor_models.REFERENCE``).
SENSOR_MODEL_REFERENCE = "distance_only"
#: ``reproduce sensor-models --target`` (``sensor_models.TARGETS``).
SENSOR_MODEL_TARGETS: tuple[str, ...] = ("pedestrians", "occupancy")

#: ``reproduce landmarks --selection`` (``landmarks.config.SELECTION_CRITERIA``).
LANDMARK_SELECTION_CRITERIA: tuple[str, ...] = ("macro_log_gain", "macro_ratio")
#: ``reproduce landmarks --samples`` (``landmarks.config.SAMPLE_SELECTIONS``).
LANDMARK_SAMPLE_SELECTIONS: tuple[str, ...] = ("boxes", "nearest")

#: ``reproduce dut --placements``: the ego placements, the main one first (``dut._default_placements``).
DUT_PLACEMENTS: tuple[str, ...] = ("behind_10m", "behind_8m", "behind_12m", "adjacent_lane")
#: ``reproduce dut --best-candidates`` (``dut.config.BEST_CANDIDATES``).
DUT_BEST_CANDIDATES: tuple[str, ...] = ("kmeans", "gmm", "mlp")
#: Most bootstrap resamples ``reproduce dut --bootstrap`` accepts (``dut.MAX_BOOTSTRAP``).
DUT_MAX_BOOTSTRAP = 100_000

#: ``reproduce online`` defaults (the fields of ``online.OnlineExperimentConfig``).
ONLINE_DEFAULTS: dict[str, int] = {"n_trials": 150, "n_actions": 10, "lead_cars": 1, "left_lane_cars": 1}

#: ``fit occupancy --model``: short names and every variant (``fit_occupancy.MODEL_KINDS``).
FIT_MODEL_KINDS: tuple[str, ...] = (
    "calibrated",
    "paper",
    "pedestrian_layer_calibrated",
    "pedestrian_layer_calibrated_distance_only",
    "people_as_sensors",
    "people_as_sensors_calibrated",
    "people_as_sensors_calibrated_distance_only",
    "people_as_sensors_distance_only",
    "people_as_sensors_hidden_only",
)

#: ``data fetch --timeout`` default [s] (``datasets.fetch._TIMEOUT_S``).
FETCH_TIMEOUT_S = 10.0

#: ``reproduce driving --trials`` defaults (``driving.config.DrivingConfig.n_trials`` and ``quick_config``).
DRIVING_DEFAULT_TRIALS = 150
DRIVING_QUICK_TRIALS = 40

#: ``pasmap plot STUDY``: the studies whose figures can be redrawn from saved results, with the
#: module that redraws them (``pasmap.experiments.<module>.plots.redraw``).
PLOT_STUDIES: dict[str, str] = {
    "occupancy": "occupancy",
    "dut": "dut",
    "sensor-models": "sensor_models",
    "landmarks": "landmarks",
    "driving": "driving",
}
