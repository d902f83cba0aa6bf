"""``pasmap reproduce landmarks`` end to end on small synthetic JAAD trees (and on the real zip)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pasmap.cli import main
from pasmap.datasets import load_jaad
from pasmap.errors import PasmapError
from pasmap.experiments.landmarks import (
    ACTIONS,
    LandmarkConfig,
    extract_samples,
    run_landmarks,
)

HEADER = (
    "<annotations><version>1.1</version><meta><task><id>1</id><name>{vid}</name><size>{n}</size>"
    "<original_size><width>1920</width><height>1080</height></original_size></task></meta>"
)


def _box(frame: int, u: float, h: float, occluded: int, tid: str) -> str:
    occ = "part" if occluded else "none"
    return (
        f'<box frame="{frame}" keyframe="1" occluded="{occluded}" outside="0" xbr="{u + 10}" '
        f'xtl="{u - 10}" ybr="{500 + h}" ytl="500">'
        f'<attribute name="id">{tid}</attribute><attribute name="occlusion">{occ}</attribute></box>'
    )


def make_tree(root: Path, n_videos: int, seed: int, n_frames: int = 24, first: int = 1) -> Path:
    """Synthetic clips where a stopped car means a near pedestrian, moving fast a far one.

    Box height h gives Z = 900 * 1.7 / h; near: h = 200 px (7.65 m), far: h = 60 px (25.5 m).
    """
    rng = np.random.default_rng(seed)
    for sub in ("annotations", "annotations_vehicle", "annotations_traffic"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    for v in range(n_videos):
        vid = f"video_{v + first:04d}"
        actions = [ACTIONS[(v + f // 6) % 5] for f in range(n_frames)]
        boxes = []
        for f, action in enumerate(actions):
            h = {"stopped": 200.0, "moving_fast": 60.0}.get(action, rng.choice([60.0, 110.0, 200.0]))
            u = 960 + rng.uniform(-300, 300) * h / 100
            boxes.append(_box(f, u, h, 1, f"0_{v}_1"))
            boxes.append(_box(f, 500, 100, 0, f"0_{v}_2"))  # unoccluded: never a sample
        track_a = '<track label="ped">' + "".join(boxes[0::2]) + "</track>"
        track_b = '<track label="pedestrian">' + "".join(boxes[1::2]) + "</track>"
        (root / "annotations" / f"{vid}.xml").write_text(
            HEADER.format(vid=vid, n=n_frames) + track_a + track_b + "</annotations>"
        )
        frames = "".join(f'<frame action="{a}" id="{i}" />' for i, a in enumerate(actions))
        (root / "annotations_vehicle" / f"{vid}_vehicle.xml").write_text(f"<vehicle_info>{frames}</vehicle_info>")
        cross = "".join(
            f'<frame id="{i}" ped_crossing="{int(a == "stopped")}" ped_sign="0" stop_sign="0" traffic_light="n/a" />'
            for i, a in enumerate(actions)
        )
        (root / "annotations_traffic" / f"{vid}_traffic.xml").write_text(
            f"<traffic_scene><road_type>street</road_type>{cross}</traffic_scene>"
        )
    return root


SMALL = {"candidate_degrees": (1, 2), "candidate_C": (0.1, 1.0), "cv_folds": 2}


def test_samples_follow_the_protocol(tmp_path: Path) -> None:
    data = load_jaad(make_tree(tmp_path, 2, seed=0))
    samples = extract_samples(data, LandmarkConfig())
    # one sample per occluded ped/pedestrian box in the grid: every occluded box here is in it
    assert len(samples) == 2 * 24
    assert set(np.unique(samples.video)) == {0, 1}
    stopped = samples.action == ACTIONS.index("stopped")
    np.testing.assert_allclose(samples.xz_m[stopped, 1], 900 * 1.7 / 200)
    # near samples (7.65 m, sigma about 0.8 m) keep all their mass in the grid; far ones lose some
    np.testing.assert_allclose(samples.soft_truth[stopped].sum(axis=1), 1.0, atol=1e-6)
    assert (samples.soft_truth.sum(axis=1) <= 1 + 1e-9).all()
    assert (samples.context[stopped, 0] == 1).all() and (samples.context[~stopped, 0] == 0).all()


def test_runner_writes_the_table_and_learns_the_signal(tmp_path: Path) -> None:
    data = load_jaad(make_tree(tmp_path / "data", 12, seed=1))
    config = LandmarkConfig(seed=4, n_splits=2, train_fraction=0.5, **SMALL)
    out = tmp_path / "out"
    table = run_landmarks(data, config, out, progress=False)
    for name in (
        "table2.json",
        "table2.md",
        "config.json",
        "fig8_landmark_posterior.png",
        "landmark_posteriors_by_action.png",
    ):
        assert (out / name).is_file(), name
    on_disk = json.loads((out / "table2.json").read_text())
    assert on_disk == json.loads(json.dumps(table))
    assert set(on_disk["actions"]) == set(ACTIONS)
    for entry in on_disk["actions"].values():
        assert {"uniform_prior", "people_as_sensors", "improvement_ratio", "n_test_samples"} <= set(entry)
    assert {"uniform_prior", "people_as_sensors", "log_gain_nats"} <= set(on_disk["overall"])
    assert set(on_disk["hard"]["actions"]) == set(ACTIONS)
    assert (on_disk["seed"], on_disk["n_train_videos"], on_disk["n_test_videos"]) == (4, 6, 6)
    # stopped -> near pedestrians: the posterior must beat the uniform prior clearly
    assert on_disk["actions"]["stopped"]["improvement_ratio"] > 0.5
    assert on_disk["actions"]["moving_fast"]["improvement_ratio"] > 0.3
    assert on_disk["hard"]["actions"]["stopped"]["uniform_prior"] == pytest.approx(1 / 15)
    assert on_disk["overall"]["log_gain_nats"] > 0
    # table2.md shows this run's numbers, not only the paper's: each action row, to the digits printed.
    rows = {}
    for line in (out / "table2.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] in {a.replace("_", " ").capitalize() for a in ACTIONS}:
            rows.setdefault(cells[0], cells[1:])  # the first table: Table II
    assert len(rows) == len(ACTIONS)
    for name in ACTIONS:
        printed = rows[name.replace("_", " ").capitalize()]
        ours, extended = on_disk["actions"][name], on_disk["extended"]["actions"][name]
        expected = [
            ours["uniform_prior"],
            ours["people_as_sensors"],
            ours["improvement_ratio"],
            extended["people_as_sensors"],
            extended["improvement_ratio"],
        ]
        assert [float(x.replace("\u2212", "-")) for x in printed[3:8]] == pytest.approx(expected, abs=5e-4), name
        assert int(printed[-1]) == ours["n_test_samples"], name


def test_same_seed_same_files_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data_dir = make_tree(tmp_path / "data", 6, seed=2)
    test_dir = make_tree(tmp_path / "test", 3, seed=3, first=101)
    outs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        status = main(
            [
                "reproduce",
                "landmarks",
                "--jaad",
                str(data_dir),
                "--test-jaad",
                str(test_dir),
                "--seed",
                "7",
                "--out",
                str(out),
                "--no-cache",
                "--quiet",
            ]
        )
        assert status == 0
        outs.append(out)
    assert "Table II" in capsys.readouterr().out
    names = sorted(p.name for p in outs[0].iterdir())
    assert names == sorted(p.name for p in outs[1].iterdir())
    for name in names:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    table = json.loads((outs[0] / "table2.json").read_text())
    assert (table["n_train_videos"], table["n_test_videos"], table["n_splits"]) == (6, 3, 1)
    assert table["evaluation"] == "separate test set"


def test_cli_user_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(["reproduce", "landmarks", "--jaad", str(tmp_path / "missing.zip"), "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("pasmap: error:") and err.count("\n") == 1


def test_config_is_checked() -> None:
    with pytest.raises(PasmapError, match="train_fraction"):
        LandmarkConfig(train_fraction=1.5)
    with pytest.raises(PasmapError, match="candidate_context"):
        LandmarkConfig(candidate_context=("weather",))
    with pytest.raises(PasmapError, match="labels"):
        LandmarkConfig(labels=("car",))


@pytest.mark.realdata
def test_real_sample_count_is_near_the_paper(jaad_zip: Path, tmp_path: Path) -> None:
    data = load_jaad(jaad_zip, cache=True, cache_dir=tmp_path)
    samples = extract_samples(data, LandmarkConfig())
    # 220 of 346 videos; the paper has 76,514 samples over all 346 (PROTOCOLS.md: ~74k)
    assert 40_000 < len(samples) < 45_000
    prior = samples.soft_truth.sum(axis=1) / 15
    assert prior.mean() == pytest.approx(0.064, abs=0.001)  # the paper's uniform-prior column


def test_overlapping_train_and_test_videos_are_refused(tmp_path: Path) -> None:
    data = load_jaad(make_tree(tmp_path / "data", 3, seed=5))
    with pytest.raises(PasmapError, match="also training videos"):
        run_landmarks(data, LandmarkConfig(**SMALL), tmp_path / "out", data, progress=False)


def test_cli_bad_train_fraction_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "x.zip").write_bytes(b"")  # the CLI checks that --jaad exists before anything else
    status = main(
        [
            "reproduce",
            "landmarks",
            "--jaad",
            str(tmp_path / "x.zip"),
            "--train-fraction",
            "1.5",
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err
    assert status == 2 and "train_fraction must be in (0, 1)" in err and err.count("\n") == 1


def test_layering_of_the_case2_modules() -> None:
    """matplotlib only where plots are drawn; the core modules import no model or data code."""
    import subprocess
    import sys

    code = (
        "import sys, pasmap.landmarks, pasmap.sensor_models.logit, pasmap.datasets.jaad;"
        "core = 'matplotlib' in sys.modules, 'pasmap.experiments' in sys.modules;"
        "import pasmap.experiments.landmarks;"
        "print(core, 'matplotlib' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(False, False) False"
    import pasmap.landmarks as core

    assert not any(name.startswith("sklearn") for name in vars(core))


# ---------------------------------------------------------------------------------------------
# Sample selection (boxes / nearest), the bounds, and what the results files record.


def _one_video_tree(root: Path, frames: list[list[tuple[str, float, float, int]]]) -> Path:
    """One 1920x1080 clip; per frame a list of (label, u, h, occluded) boxes, one track each."""
    for sub in ("annotations", "annotations_vehicle", "annotations_traffic"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    tracks: dict[int, list[str]] = {}
    labels: dict[int, str] = {}
    for f, boxes in enumerate(frames):
        for k, (label, u, h, occluded) in enumerate(boxes):
            tracks.setdefault(k * 10 + f, []).append(_box(f, u, h, occluded, f"t{k}_{f}"))
            labels[k * 10 + f] = label
    body = "".join(f'<track label="{labels[t]}">' + "".join(b) + "</track>" for t, b in sorted(tracks.items()))
    n = len(frames)
    (root / "annotations" / "video_0001.xml").write_text(HEADER.format(vid="video_0001", n=n) + body + "</annotations>")
    acts = "".join(f'<frame action="stopped" id="{i}" />' for i in range(n))
    (root / "annotations_vehicle" / "video_0001_vehicle.xml").write_text(f"<vehicle_info>{acts}</vehicle_info>")
    traffic = "".join(
        f'<frame id="{i}" ped_crossing="0" ped_sign="0" stop_sign="0" traffic_light="n/a" />' for i in range(n)
    )
    (root / "annotations_traffic" / "video_0001_traffic.xml").write_text(
        f"<traffic_scene><road_type>street</road_type>{traffic}</traffic_scene>"
    )
    return root


def test_nearest_takes_the_tallest_pedestrian_of_each_frame_when_occluded(tmp_path: Path) -> None:
    # Z = 900 * 1.7 / h: h = 200 px -> 7.65 m, h = 100 px -> 15.3 m, h = 60 px -> 25.5 m.
    # X = (u - 960) * 1.7 / h: u = 2000, h = 100 -> 17.7 m, outside the grid (|X| <= 12.5 m).
    frames = [
        [("ped", 960, 200, 1), ("pedestrian", 1000, 60, 1)],  # tallest occluded: 1 sample
        [("ped", 960, 200, 0), ("ped", 900, 60, 1)],  # tallest visible: none
        [("people", 960, 300, 1), ("ped", 960, 100, 1)],  # a group is no pedestrian: the ped
        [("ped", 2000, 100, 1), ("ped", 960, 60, 1)],  # tallest outside the grid: none
    ]
    data = load_jaad(_one_video_tree(tmp_path, frames))
    boxes = extract_samples(data, LandmarkConfig(samples="boxes"))
    nearest = extract_samples(data, LandmarkConfig(samples="nearest"))
    assert sorted(boxes.frame.tolist()) == [0, 0, 1, 2, 3]
    assert nearest.frame.tolist() == [0, 2]
    np.testing.assert_allclose(nearest.xz_m[:, 1], [900 * 1.7 / 200, 900 * 1.7 / 100])
    np.testing.assert_allclose(nearest.xz_m[:, 0], [0.0, 0.0])


def test_samples_choice_is_recorded_and_checked(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    data_dir = make_tree(tmp_path / "data", 8, seed=6)
    out = tmp_path / "out"
    argv = ["reproduce", "landmarks", "--jaad", str(data_dir), "--samples", "nearest"]
    argv += ["--n-splits", "1", "--train-fraction", "0.5", "--out", str(out), "--no-cache"]
    assert main([*argv, "--quiet"]) == 0
    table = json.loads((out / "table2.json").read_text())
    config = json.loads((out / "config.json").read_text())
    assert table["samples"] == config["samples"] == "nearest"
    assert "samples: nearest" in (out / "table2.md").read_text()
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(["reproduce", "landmarks", "--jaad", str(data_dir), "--samples", "all"])
    assert exit_info.value.code == 2 and "invalid choice: 'all'" in capsys.readouterr().err
    with pytest.raises(PasmapError, match="samples must be one of"):
        LandmarkConfig(samples="all")


def _hand_samples(cells_xz: list[tuple[float, float]], actions: list[int]):  # noqa: ANN202
    from pasmap.experiments.landmarks import LandmarkSamples
    from pasmap.landmarks import hard_cell_masses

    grid = LandmarkConfig().grid()
    xz = np.array(cells_xz, dtype=float)
    hard = hard_cell_masses(xz, grid)
    n = len(xz)
    return LandmarkSamples(
        video_ids=("video_0001",),
        video=np.zeros(n, dtype=np.int64),
        frame=np.arange(n, dtype=np.int64),
        action=np.array(actions, dtype=np.int64),
        xz_m=xz,
        context=np.zeros((n, 6)),
        soft_truth=hard,
        hard_truth=hard,
    )


def test_point_mass_range_bounds_action_only_posteriors_and_beats_the_reference() -> None:
    from pasmap.experiments.landmarks.models import empirical_reference, point_mass_range

    stopped = ACTIONS.index("stopped")
    # three stopped samples in the cell around (0, 5) m, one in the cell around (5, 5) m
    test = _hand_samples([(0, 5), (0, 5), (0, 5), (5, 5)], [stopped] * 4)
    bounds = point_mass_range(test)["stopped"]
    assert (bounds["min_cell"], bounds["max_cell"]) == (0.0, 0.75)
    # one action only: p(a | c) = 1 in both populated cells, so the posterior is 1/2 on each and
    # the mean score is (3 * 0.5 + 1 * 0.5) / 4 = 0.5, below all mass on the first cell (0.75)
    reference = empirical_reference(test, LandmarkConfig())
    assert reference.hard.mean() == pytest.approx(0.5)
    # any posterior that depends on the action alone lies inside the range
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.dirichlet(np.ones(15))
        mean_score = float((test.hard_truth @ q).mean())
        assert bounds["min_cell"] - 1e-12 <= mean_score <= bounds["max_cell"] + 1e-12


def test_nearest_run_is_deterministic(tmp_path: Path) -> None:
    data = load_jaad(make_tree(tmp_path / "data", 8, seed=8))
    config = LandmarkConfig(seed=3, n_splits=2, train_fraction=0.5, samples="nearest", **SMALL)
    first = run_landmarks(data, config, tmp_path / "a", progress=False)
    second = run_landmarks(data, config, tmp_path / "b", progress=False)
    assert first == second
    for name in ("table2.json", "config.json", "table2.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


# ---------------------------------------------------------------------------------------------
# The figures, redrawn from the figure data a run saves.

FIGURES = ("fig8_landmark_posterior.png", "landmark_posteriors_by_action.png")


def test_redraw_gives_the_run_s_figures_byte_for_byte(tmp_path: Path) -> None:
    from pasmap.experiments.landmarks import plots

    data = load_jaad(make_tree(tmp_path / "data", 6, seed=9))
    out = tmp_path / "out"
    run_landmarks(data, LandmarkConfig(seed=2, n_splits=1, train_fraction=0.5, **SMALL), out, progress=False)
    assert {"figure_data.json", "figure_data.npz", *FIGURES} <= {p.name for p in out.iterdir()}
    with np.load(out / "figure_data.npz", allow_pickle=False) as npz:
        assert npz["stopped"].shape == (3, 15) and npz["by_action_linear"].shape == (len(ACTIONS), 15)
        np.testing.assert_allclose(npz["stopped"][0], 1 / 15)  # the uniform prior's panel
        np.testing.assert_allclose(npz["by_action_extended"].sum(axis=1), 1.0)  # each a posterior over cells
    record = json.loads((out / "figure_data.json").read_text())
    assert record["actions"] == list(ACTIONS) and "split seed 2" in record["note"]
    redrawn = tmp_path / "redrawn"
    redrawn.mkdir()
    assert [p.name for p in plots.redraw(out, redrawn)] == list(FIGURES)
    for name in FIGURES:
        assert (redrawn / name).read_bytes() == (out / name).read_bytes(), name
    # the CLI: pasmap plot landmarks
    assert main(["plot", "landmarks", "--from", str(out), "--out", str(tmp_path / "cli")]) == 0
    for name in FIGURES:
        assert (tmp_path / "cli" / name).read_bytes() == (out / name).read_bytes(), name


def test_redraw_without_figure_data_names_the_file_and_the_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from pasmap.experiments.landmarks import plots

    with pytest.raises(PasmapError, match=r"figure_data\.json is missing; `pasmap reproduce landmarks"):
        plots.redraw(tmp_path, tmp_path)
    (tmp_path / "figure_data.json").write_text("{}")
    with pytest.raises(PasmapError, match=r"figure_data\.npz is missing"):
        plots.redraw(tmp_path, tmp_path)
    capsys.readouterr()
    assert main(["plot", "landmarks", "--from", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("pasmap: error:") and "figure_data" in err and err.count("\n") == 1
