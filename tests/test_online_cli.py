"""CLI smoke tests of the online commands on a tiny study: fit occupancy -> replay -> files."""

from __future__ import annotations

import json

import pytest

from pasmap.cli import main


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("model")
    assert main(["fit", "occupancy", "--trials", "20", "--k", "3", "--seed", "1", "--out", str(out)]) == 0
    return out


def test_fit_occupancy_writes_a_loadable_model(model_dir):
    from pasmap.imputation import PeopleAsSensors

    model = PeopleAsSensors.load(model_dir)
    assert model.config.n_actions == 3
    document = json.loads((model_dir / "model.json").read_text())
    assert set(document["extra"]["warning_threshold"]) == {"online", "standard_grid"}


def test_replay_writes_mcap_gif_json(model_dir, tmp_path):
    from mcap.reader import make_reader

    assert main(["replay", "--model", str(model_dir), "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "replay.json").read_text())
    assert summary["frames"] > 50 and summary["frames_per_second"] > 0
    assert "frame_ap" in summary["driver_evidence"]["online"]
    counts: dict[str, int] = {}
    with open(tmp_path / "replay.mcap", "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert set(counts.values()) == {summary["frames"]}
    assert (tmp_path / "replay.gif").stat().st_size > 1000


def test_replay_with_a_damaged_model_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "model.json").write_text("{not json")
    assert main(["replay", "--model", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "model.json" in err and "Traceback" not in err


def test_reproduce_online_smoke(tmp_path):
    from pasmap.experiments.online import OnlineExperimentConfig, run

    table = run(
        OnlineExperimentConfig(n_trials=15, n_actions=3, n_boot=20, lead_cars=0, left_lane_cars=0),
        tmp_path,
        progress=False,
    )
    block = table["driver_evidence"]
    assert block["reference"] == "one_shot_one_driver"
    assert set(block["paired_vs_reference"]) >= {"filtered_one_driver", "filtered_all_drivers_dempster_shafer"}
    assert (tmp_path / "online.md").exists() and (tmp_path / "online.json").exists()
