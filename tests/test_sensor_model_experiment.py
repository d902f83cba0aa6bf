"""``pasmap reproduce sensor-models`` end to end on a tiny configuration, and the DUT selection helper."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import beta

from pasmap.cli import build_parser, main
from pasmap.errors import PasmapError
from pasmap.experiments import sensor_models as sm
from pasmap.experiments.sensor_models import plots
from pasmap.experiments.sensor_models import runner as sm_runner
from pasmap.experiments.sensor_models import thresholds as sm_thresholds
from pasmap.experiments.sensor_models import trials as sm_trials
from pasmap.imputation import ImputationConfig, PeopleAsSensors
from pasmap.lidar import CellState, InverseSensorModel
from pasmap.pipeline import MappingConfig
from pasmap.selection import select_sensor_model_by_grouped_cv
from pasmap.sim import StudyConfig, simulate_study

KEYS = {
    "pedestrian_cell_auroc",
    "pedestrian_cell_ap",
    "frame_auroc",
    "frame_ap",
    "lead_time_s_mean",
    "lead_time_s_median",
    "warned_before_lidar_share",
    "false_warning_trial_share",
    "n_false_warnings",
    "warning_threshold",
    "false_warning_share",
    "false_warning_share_ci95",
    "lead_share_of_oracle",
    "psi_avg",
    "fit_s_per_frame",
    "predict_s_per_frame",
}


TINY = sm.SensorModelsConfig(
    n_trials=20,
    seed=1,
    histories_s=(0.5, 2.0),
    kmeans_k=(2,),
    gmm_k=(2,),
    fit_stride=8,
    n_bootstrap=20,
    scheduler="synchronous",
    families=("distance_only", "kmeans", "gmm"),
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One tiny run, with spies on the out-of-fold fits and scores and on the test trials."""
    out = tmp_path_factory.mktemp("tiny")
    spy: dict[str, list] = {"fits": [], "scores": [], "test_ids": []}
    fit, score, score_chunk = sm_thresholds.fit_spec, sm_thresholds.score_trial, sm_runner.score_chunk

    def spy_fit(spec, train, *args):
        model = fit(spec, train, *args)
        spy["fits"].append((spec, model, [t.episode_id for t in train], [t.steps for t in train]))
        return model

    def spy_score(model, history_s, trial, shared):
        record = score(model, history_s, trial, shared)
        spy["scores"].append((model, trial.episode_id, trial.group, trial.steps, record))
        return record

    def spy_test(episodes, shared):
        spy["test_ids"] += [e.episode_id for e in episodes]
        return score_chunk(episodes, shared)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sm_thresholds, "fit_spec", spy_fit)
        mp.setattr(sm_thresholds, "score_trial", spy_score)
        mp.setattr(sm_runner, "score_chunk", spy_test)
        table = sm.run(TINY, out, progress=False)
    return out, table, spy


def test_tiny_run_writes_the_driver_evidence_block(tiny_run):
    tmp_path, table, _ = tiny_run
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

    # ``pasmap plot sensor-models`` redraws the very same PNGs from the saved JSON alone.
    results = tmp_path.parent / f"{tmp_path.name}_results_only"
    results.mkdir()
    (results / "sensor_models.json").write_bytes((tmp_path / "sensor_models.json").read_bytes())
    redrawn = tmp_path.parent / f"{tmp_path.name}_redrawn"
    assert main(["plot", "sensor-models", "--from", str(results), "--out", str(redrawn)]) == 0
    for name in ("fig_sensor_models.png", "fig_sensor_models_reliability.png"):
        assert (redrawn / name).read_bytes() == (tmp_path / name).read_bytes(), name


CALIBRATION_KEYS = {
    "threshold",
    "n_negatives",
    "n_warned",
    "out_of_fold_false_warning_share",
    "upper_bound",
    "bound_met",
    "test_false_warning_share",
    "test_false_warning_share_ci95",
    "target",
}


def _fits(spy):
    """Per out-of-fold fit: its family, the trials it was fitted on (and their steps), those it scored."""
    fits = {id(model): (spec.family, ids, steps, []) for spec, model, ids, steps in spy["fits"]}
    for model, episode, *_ in spy["scores"]:
        fits[id(model)][3].append(episode)
    return list(fits.values())


def test_out_of_fold_fits_never_see_the_trials_they_score_nor_a_test_trial(tiny_run):
    _, table, spy = tiny_run
    methods = list(table["driver_evidence"]["methods"])
    test_ids = set(spy["test_ids"])
    assert len(test_ids) == table["n_test_trials"]
    pool_steps = {episode: steps for _, episode, _, steps, _ in spy["scores"]}
    assert len(pool_steps) == table["n_train_trials"] + table["n_validation_trials"]
    assert not set(pool_steps) & test_ids
    for family, ids, steps, scored in _fits(spy):
        assert not set(ids) & set(scored)  # never the fold's own trials
        assert not set(ids) & test_ids and set(ids) < set(pool_steps)  # only other pool trials
        # fitted on every fit_stride-th valid step, as the final fits; scored on every one
        for episode, fitted_steps in zip(ids, steps, strict=True):
            assert np.array_equal(fitted_steps, pool_steps[episode][:: TINY.fit_stride]), family
    for name in methods:  # each model scores every pool trial exactly once
        scored = [e for family, _, _, s in _fits(spy) if family == name for e in s]
        assert sorted(scored) == sorted(pool_steps)
    calibration = table["driver_evidence"]["warning_threshold_calibration"]
    assert calibration["n_folds"] == TINY.threshold_folds == 5
    assert calibration["n_folds_used"] == 2  # 2 pool trials per subject fill two folds
    assert len(spy["fits"]) == len(methods) * 2


def test_folds_are_by_trial_within_subject(tiny_run):
    _, _, spy = tiny_run
    subject = {episode: group for _, episode, group, _, _ in spy["scores"]}
    for family, ids, _, scored in _fits(spy):
        # every subject is both fitted on and scored in every fold: folds split trials, not subjects
        assert {subject[e] for e in ids} == {subject[e] for e in scored} == set(subject.values()), family


def test_thresholds_are_the_clopper_pearson_choice_on_the_out_of_fold_maxima(tiny_run):
    tmp_path, table, spy = tiny_run
    saved = json.loads((tmp_path / "sensor_models.json").read_text())
    block = saved["driver_evidence"]
    calibration = block["warning_threshold_calibration"]
    assert calibration["confidence"] == 0.95 and calibration["target"] == block["false_warning_target"] == 0.1
    assert saved["warning_threshold_rule"] == calibration["negatives"] == "trials"
    families = {id(model): spec.family for spec, model, _, _ in spy["fits"]}
    for name, c in calibration["methods"].items():
        assert CALIBRATION_KEYS <= set(c)
        # the out-of-fold negatives' maxima, straight from the spied scores
        maxima = np.array(
            [
                r.frame_score["m"].max() if r.frame_score["m"].size else 0.0
                for m, _, _, _, r in spy["scores"]
                if families[id(m)] == name and not r.frame_positive.any()
            ]
        )
        n = maxima.size
        bounds = [beta.ppf(0.95, k + 1, n - k) if k < n else 1.0 for k in range(n + 1)]
        allowed = max([k for k in range(n) if bounds[k] <= 0.1], default=-1)
        warned = int(np.sum(maxima >= c["threshold"]))
        assert c["n_negatives"] == n and c["n_warned"] == warned == max(allowed, 0)
        assert c["upper_bound"] == pytest.approx(bounds[warned])
        assert c["bound_met"] == (bounds[warned] <= 0.1)
        assert block["methods"][name]["warning_threshold"] == c["threshold"]
        assert c["test_false_warning_share"] == block["methods"][name]["false_warning_share"]
        assert c["test_false_warning_share_ci95"] == block["methods"][name]["false_warning_share_ci95"]
    text = (tmp_path / "sensor_models.md").read_text()
    assert "## Warning thresholds (out of fold" in text and "test false warnings [95% CI] / target" in text


def test_redraw_without_results_names_the_file_and_the_command(tmp_path):
    with pytest.raises(PasmapError, match=r"sensor_models\.json is missing; 'pasmap reproduce sensor-models"):
        plots.redraw(tmp_path, tmp_path)
    (tmp_path / "sensor_models.json").write_text('{"best": "gmm"}')
    with pytest.raises(PasmapError, match="lacks driver_evidence, reliability_validation"):
        plots.redraw(tmp_path, tmp_path)


def test_figures_list_models_in_the_study_order_whatever_the_json_order():
    # sensor_models.json sorts its keys; the figures keep the order the study scores the models in.
    names = ["mlp", "kmeans_paper", "gmm", "approach", "kmeans", "zz_other", "approach_mlp", "distance_only"]
    assert plots._ordered(names) == [
        "distance_only",
        "kmeans",
        "gmm",
        "mlp",
        "approach",
        "approach_mlp",
        "kmeans_paper",
        "zz_other",
    ]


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
        "distance_only": ImputationConfig(
            n_actions=4, feature_set="distance_only", fuse_cells="hidden", hidden_prior="base_rate"
        ),
        "gmm": ImputationConfig(n_actions=4, sensor_model="gmm", fuse_cells="hidden", hidden_prior="base_rate"),
    }
    choice = select_sensor_model_by_grouped_cv(
        feats, truth, states, valid, groups, candidates, InverseSensorModel(), n_folds=3
    )
    assert choice.best == "gmm" and choice.log_loss["gmm"] < choice.log_loss["distance_only"]
    assert choice.n_folds == 3 and choice.threshold == 0.6 and not choice.psi_by_threshold

    # A caller's fit sees only the inner training episodes; thresholds come from held-out psi.
    seen = []

    def fit(options, train):
        seen.append(train)
        x, y = np.concatenate([feats[i] for i in train]), np.concatenate([truth[i] for i in train])
        return PeopleAsSensors(options).fit(
            x, y, np.concatenate([valid[i] for i in train]), cell_states=np.concatenate([states[i] for i in train])
        )

    again = select_sensor_model_by_grouped_cv(
        feats,
        truth,
        states,
        valid,
        groups,
        candidates,
        InverseSensorModel(),
        n_folds=3,
        thresholds=(0.3, 0.5, 0.7),
        fit=fit,
    )
    assert again.log_loss == choice.log_loss  # the same fits as the default
    assert again.threshold in (0.3, 0.5, 0.7) and set(again.psi_by_threshold) == {0.3, 0.5, 0.7}
    assert sorted(set(seen)) == [(0, 1, 3, 4), (0, 2, 3, 5), (1, 2, 4, 5)]  # each inner fold leaves 2 clips out


def test_grouped_selection_skips_a_candidate_that_cannot_be_fitted():
    rng = np.random.default_rng(1)
    feats = [rng.normal(size=(30, 3)) for _ in range(4)]
    truth = [np.zeros((30, 2, 2), dtype=bool) for _ in range(4)]
    for t in truth:
        t[::3, 0, 0] = True
    states = [np.full((30, 2, 2), CellState.UNKNOWN, dtype=np.int8) for _ in range(4)]
    valid = [np.ones((30, 2, 2), dtype=bool) for _ in range(4)]
    candidates = {  # k = 100 actionlets from 60 training maps: TooFewMapsError in every inner fold
        "too_many_actionlets": ImputationConfig(n_actions=100, fuse_cells="hidden", hidden_prior="base_rate"),
        "kmeans": ImputationConfig(n_actions=2, fuse_cells="hidden", hidden_prior="base_rate"),
    }
    choice = select_sensor_model_by_grouped_cv(
        feats, truth, states, valid, ["a", "b", "c", "d"], candidates, InverseSensorModel(), n_folds=2
    )
    assert choice.best == "kmeans" and choice.log_loss["too_many_actionlets"] == float("inf")


def test_thinning_a_full_trial_keeps_the_strided_trials_values():
    # The pool keeps every valid step; the fits thin it. The fits see what trial_data(f, stride) gave.
    (frames,) = sm_trials.map_chunk(simulate_study(StudyConfig(n_trials=1), seed=4), MappingConfig())
    full, strided = sm_trials.trial_data(frames), sm_trials.trial_data(frames, 3)
    thin = sm_trials.thinned(full, 3)
    names = ("time_s", "signals", "steps", "truth", "cell_states", "covered", "approach")
    for name in (*names, "pedestrian_hidden_each", "pedestrian_seen_each"):
        np.testing.assert_array_equal(getattr(thin, name), getattr(strided, name), err_msg=name)
    np.testing.assert_array_equal(sm_trials.features(thin, 1.0, 10), sm_trials.features(strided, 1.0, 10))
    assert sm_trials.thinned(full, 1) is full and full.steps.size > strided.steps.size
