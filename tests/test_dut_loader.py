"""DUT loader: the synthetic fixture folder, a zip of it, malformed files, and the shared zip."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pasmap.datasets import load_dut
from pasmap.datasets.dut import DutSource, session_of
from pasmap.errors import DataFormatError
from pasmap.trajectory import AgentKind

FIXTURE = Path(__file__).parent / "fixtures" / "dut"
ROOT = "vci-dataset-dut-master"
TRAJ = f"{ROOT}/data/trajectories_filtered"


@pytest.fixture()
def fixture_copy(tmp_path: Path) -> Path:
    """A writable copy of the fixture folder, for breaking files."""
    target = tmp_path / "dut"
    shutil.copytree(FIXTURE / ROOT, target / ROOT)
    return target


def test_loads_fixture_folder_into_common_frame() -> None:
    clips = load_dut(FIXTURE)
    assert [c.name for c in clips] == ["intersection_01", "intersection_02", "intersection_03"]
    clip = clips[0]
    assert clip.fps == pytest.approx(23.98)
    assert clip.pixels_per_m == pytest.approx(28.0)
    assert clip.offset_m == pytest.approx((500 / 28.0, 200 / 28.0))
    car = clip.vehicles[0]
    assert car.kind == AgentKind.VEHICLE
    # the generator drives the car along common x = 30.5 m: the offset has been added back
    assert np.allclose(car.xy_m[:, 0], 30.5, atol=2e-3)
    assert car.frame[0] == 5 and np.all(np.diff(car.frame) == 1)
    assert car.heading_rad[0] == pytest.approx(1.571)
    ped = clip.pedestrians[0]
    assert ped.kind == AgentKind.PEDESTRIAN
    assert np.allclose(ped.speed_mps, 1.6, atol=0.2)
    assert abs(np.cos(ped.heading_rad[0])) > 0.99
    x_min, y_min, x_max, y_max = clip.crop_bounds_m(margin_m=1.0)
    assert x_min == pytest.approx(500 / 28 + 1) and x_max == pytest.approx((500 + 750) / 28 - 1)
    assert clip.time_s(np.array([1, 25]))[1] == pytest.approx(24 / 23.98)


def test_zip_and_folder_give_identical_tracks(tmp_path: Path) -> None:
    archive = tmp_path / "DUT.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for path in sorted((FIXTURE / ROOT).rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(FIXTURE).as_posix())
    a, b = load_dut(FIXTURE), load_dut(archive, clips=["intersection_02"])
    assert b[0].name == "intersection_02"
    for ta, tb in zip(a[1].vehicles + a[1].pedestrians, b[0].vehicles + b[0].pedestrians, strict=True):
        assert np.array_equal(ta.xy_m, tb.xy_m) and np.array_equal(ta.frame, tb.frame)
    with DutSource(archive) as source:
        assert source.exists(source.background_member("intersection_01"))


def test_sessions_and_parked_cars() -> None:
    clips = load_dut(FIXTURE)
    assert [session_of(c) for c in clips] == ["intersection_01", "intersection_parked", "intersection_03"]
    assert clips[1].vehicles[0].is_parked and not clips[1].vehicles[1].is_parked


def _edit(path: Path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, count))


def test_missing_column_names_file(fixture_copy: Path) -> None:
    path = fixture_copy / TRAJ / "intersection_01_traj_veh_filtered.csv"
    _edit(path, "psi_est", "heading")
    with pytest.raises(DataFormatError, match=r"intersection_01_traj_veh_filtered\.csv.*psi_est"):
        load_dut(fixture_copy)


def test_non_numeric_value_names_file_and_row(fixture_copy: Path) -> None:
    path = fixture_copy / TRAJ / "intersection_02_traj_ped_filtered.csv"
    lines = path.read_text().splitlines()
    fields = lines[3].split(",")
    fields[3] = "abc"
    lines[3] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match=r"intersection_02_traj_ped_filtered\.csv: row 4, column 'x_est'"):
        load_dut(fixture_copy)


def test_non_finite_and_short_rows(fixture_copy: Path) -> None:
    path = fixture_copy / TRAJ / "intersection_03_traj_veh_filtered.csv"
    lines = path.read_text().splitlines()
    lines[2] = lines[2].rsplit(",", 1)[0] + ",nan"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match="row 3, column 'vel_est'.*not finite"):
        load_dut(fixture_copy)
    lines[2] = "0,2,veh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFormatError, match="row 3 has 3 fields"):
        load_dut(fixture_copy)


def test_missing_files(fixture_copy: Path, tmp_path: Path) -> None:
    (fixture_copy / TRAJ / "intersection_01_traj_ped_filtered.csv").unlink()
    with pytest.raises(DataFormatError, match=r"intersection_01_traj_ped_filtered\.csv: file is missing"):
        load_dut(fixture_copy)
    assert [c.name for c in load_dut(fixture_copy, clips=["intersection_02"])] == ["intersection_02"]
    (fixture_copy / ROOT / "data" / "ratios" / "intersection_02_ratio_pixel2meter.txt").unlink()
    with pytest.raises(DataFormatError, match=r"intersection_02_ratio_pixel2meter\.txt: file is missing"):
        load_dut(fixture_copy, clips=["intersection_02"])
    with pytest.raises(DataFormatError, match="no such file"):
        load_dut(tmp_path / "nowhere.zip")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataFormatError, match="trajectories_filtered"):
        load_dut(tmp_path / "empty")
    bad_zip = tmp_path / "bad.zip"
    bad_zip.write_text("not a zip")
    with pytest.raises(DataFormatError, match="not a zip"):
        load_dut(bad_zip)
    with pytest.raises(DataFormatError, match="intersection_99"):
        load_dut(fixture_copy, clips=["intersection_99"])


def test_known_missing_roundabout_pedestrians_load_empty(fixture_copy: Path) -> None:
    traj = fixture_copy / TRAJ
    shutil.copy(traj / "intersection_01_traj_veh_filtered.csv", traj / "roundabout_03_traj_veh_filtered.csv")
    shutil.copy(
        fixture_copy / ROOT / "data" / "ratios" / "intersection_01_ratio_pixel2meter.txt",
        fixture_copy / ROOT / "data" / "ratios" / "roundabout_03_ratio_pixel2meter.txt",
    )
    with (fixture_copy / ROOT / "crop_offsets.csv").open("a") as f:
        f.write("roundabout_03,300,200,700,600\n")
    (clip,) = load_dut(fixture_copy, scene="roundabout")
    assert clip.name == "roundabout_03" and clip.pedestrians == () and not clip.has_pedestrian_file
    assert len(load_dut(fixture_copy, scene="intersection")) == 3


def test_missing_crop_offset(fixture_copy: Path) -> None:
    path = fixture_copy / ROOT / "crop_offsets.csv"
    path.write_text("\n".join(line for line in path.read_text().splitlines() if "intersection_03" not in line) + "\n")
    with pytest.raises(DataFormatError, match=r"crop_offsets\.csv: no crop offset for clip intersection_03"):
        load_dut(fixture_copy)


@pytest.mark.realdata
def test_shared_zip_matches_protocol_counts(dut_zip_version: Path) -> None:
    """Facts of the DUT version with sha256 ``conftest.DUT_ZIP_SHA256`` (the fixture checks it)."""
    clips = load_dut(dut_zip_version, scene="intersection")
    assert len(clips) == 17
    assert sum(len(c.vehicles) for c in clips) == 42
    assert sum(len(c.pedestrians) for c in clips) == 774
    assert sum(v.is_parked for c in clips for v in c.vehicles) == 18
    assert {c.fps for c in clips} == {23.98}
    frames = sum(c.frame_range[1] - c.frame_range[0] + 1 for c in clips)
    assert frames == 5025  # 209.55 s at 23.98 fps (PROTOCOLS.md rounds it to 209.6 s)
    # the parked cars line up across clips in the common frame (data README: about 0.5 m)
    parked = np.array([v.xy_m[0] for c in clips for v in c.vehicles if v.is_parked and v.xy_m[0, 1] > 14.0])
    assert np.ptp(parked, axis=0).max() < 1.5
