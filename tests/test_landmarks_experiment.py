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
            h = {"stopped": 200.0, "moving_fast": 60.0}.get(
                action, rng.choice([60.0, 110.0, 200.0])
            )
            u = 960 + rng.uniform(-300, 300) * h / 100
            boxes.append(_box(f, u, h, 1, f"0_{v}_1"))
            boxes.append(_box(f, 500, 100, 0, f"0_{v}_2"))  # unoccluded: never a sample
        track_a = '<track label="ped">' + "".join(boxes[0::2]) + "</track>"
        track_b = '<track label="pedestrian">' + "".join(boxes[1::2]) + "</track>"
        (root / "annotations" / f"{vid}.xml").write_text(
            HEADER.format(vid=vid, n=n_frames) + track_a + track_b + "</annotations>"
        )
        frames = "".join(f'<frame action="{a}" id="{i}" />' for i, a in enumerate(actions))
        (root / "annotations_vehicle" / f"{vid}_vehicle.xml").write_text(
            f"<vehicle_info>{frames}</vehicle_info>"
        )
        cross = "".join(
            f'<frame id="{i}" ped_crossing="{int(a == "stopped")}" ped_sign="0" stop_sign="0" '
            'traffic_light="n/a" />'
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
        assert {"uniform_prior", "people_as_sensors", "improvement_ratio", "n_test_samples"} <= set(
            entry
        )
    assert {"uniform_prior", "people_as_sensors", "log_gain_nats"} <= set(on_disk["overall"])
    assert set(on_disk["hard"]["actions"]) == set(ACTIONS)
    assert (on_disk["seed"], on_disk["n_train_videos"], on_disk["n_test_videos"]) == (4, 6, 6)
    # stopped -> near pedestrians: the posterior must beat the uniform prior clearly
    assert on_disk["actions"]["stopped"]["improvement_ratio"] > 0.5
    assert on_disk["actions"]["moving_fast"]["improvement_ratio"] > 0.3
    assert on_disk["hard"]["actions"]["stopped"]["uniform_prior"] == pytest.approx(1 / 15)
    assert on_disk["overall"]["log_gain_nats"] > 0
    md = (out / "table2.md").read_text()
    assert "| Stopped | 0.064 | 0.257 | 3.040 |" in md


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
    status = main(["reproduce", "landmarks", "--jaad", str(tmp_path / "x.zip"), "--train-fraction", "1.5",
                   "--out", str(tmp_path / "out")])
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
