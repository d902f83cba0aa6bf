"""``pasmap reproduce sensor-models`` end to end on a tiny configuration, and the DUT selection helper."""

from __future__ import annotations

import json

import numpy as np

from pasmap.cli import build_parser
from pasmap.experiments import sensor_models as sm
from pasmap.imputation import ImputationConfig
from pasmap.lidar import CellState, InverseSensorModel

KEYS = {"pedestrian_cell_auroc", "pedestrian_cell_ap", "frame_auroc", "frame_ap", "lead_time_s_mean",
        "lead_time_s_median", "warned_before_lidar_share", "false_warning_trial_share", "warning_threshold",
        "psi_avg", "fit_s_per_frame", "predict_s_per_frame"}


def test_tiny_run_writes_the_driver_evidence_block(tmp_path):
    config = sm.SensorModelsConfig(
        n_trials=20, seed=1, histories_s=(0.5, 2.0), kmeans_k=(2,), gmm_k=(2,), fit_stride=8, n_bootstrap=20,
        scheduler="synchronous", families=("distance_only", "kmeans", "gmm"),
    )
    table = sm.run(config, tmp_path, progress=False)
    saved = json.loads((tmp_path / "sensor_models.json").read_text())
    block = saved["driver_evidence"]
    assert block["reference"] == "distance_only"
    assert set(block["methods"]) == {"distance_only", "kmeans", "gmm", "kmeans_paper"}
    for values in block["methods"].values():
        assert KEYS <= set(values)
    for diffs in block["paired_vs_reference"].values():
        assert set(diffs) == {"pedestrian_cell_ap", "frame_ap", "lead_time_s_mean"}
        assert all(len(v) == 3 for v in diffs.values())
    assert table["best"] in {"kmeans", "gmm"} and saved["best"] == table["best"]
    for name in ("sensor_models.md", "fig_sensor_models.png", "fig_sensor_models_reliability.png"):
        assert (tmp_path / name).stat().st_size > 0


def test_cli_registers_the_command():
    args = build_parser().parse_args(
        ["reproduce", "sensor-models", "--quick", "--seed", "3", "--scheduler", "synchronous", "--no-progress"]
    )
    assert args.experiment == "sensor-models" and args.seed == 3 and args.scheduler == "synchronous"


def test_grouped_selection_prefers_the_model_that_reads_braking():
    rng = np.random.default_rng(0)
    feats, truth, states, valid, groups = [], [], [], [], []
    for g in range(6):
        x = rng.normal(size=(200, 3))
        occ = np.zeros((200, 2, 2), dtype=bool)
        occ[:, 0, 0] = (x[:, 1] < -0.5) & (rng.random(200) < 0.9)
        feats.append(x)
        truth.append(occ)
        states.append(np.full((200, 2, 2), CellState.UNKNOWN, dtype=np.int8))
        valid.append(np.ones((200, 2, 2), dtype=bool))
        groups.append(f"clip{g}")
    candidates = {
        "distance_only": ImputationConfig(n_actions=4, feature_set="distance_only", fuse_cells="hidden",
                                          hidden_prior="base_rate"),
        "gmm": ImputationConfig(n_actions=4, sensor_model="gmm", fuse_cells="hidden", hidden_prior="base_rate"),
    }
    best, scores = sm.select_sensor_model_by_grouped_cv(
        feats, truth, states, valid, groups, candidates, InverseSensorModel(), n_folds=3
    )
    assert best == "gmm" and scores["gmm"] < scores["distance_only"]
