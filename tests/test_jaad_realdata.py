"""The JAAD loader on the shared development zip (skipped when ../shared/data is absent)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pasmap.datasets import load_jaad
from pasmap.datasets.fetch import verify_jaad_zip

pytestmark = pytest.mark.realdata


@pytest.fixture(scope="module")
def jaad(jaad_zip: Path, tmp_path_factory: pytest.TempPathFactory):
    return load_jaad(jaad_zip, cache=True, cache_dir=tmp_path_factory.mktemp("cache"))


def test_counts_match_the_data_readme(jaad) -> None:
    assert len(jaad) == 220
    boxes = sum(len(v.boxes) for v in jaad.videos)
    frames = sum(v.n_frames for v in jaad.videos)
    # counted independently with ElementTree when the fixture data was prepared
    assert boxes == 232_917
    assert frames == 51_570
    widths = [v.width_px for v in jaad.videos]
    assert widths.count(1920) == 214 and widths.count(1280) == 6
    labels = np.bincount(np.concatenate([v.boxes.label for v in jaad.videos]), minlength=3)
    assert labels.tolist() == [76_739, 148_083, 8_095]  # pedestrian, ped, people
    occluded = np.concatenate([v.boxes.occluded for v in jaad.videos])
    occlusion = np.concatenate([v.boxes.occlusion for v in jaad.videos])
    np.testing.assert_array_equal(occluded, occlusion > 0)  # the flag equals part-or-full
    # the official test split is not in the development zip: listed, not loaded
    assert len(jaad.splits["all_videos"]["test"]) == 126
    assert jaad.split("all_videos", "test") == ()
    assert len(jaad.split("all_videos", "train")) + len(jaad.split("all_videos", "val")) == 220


def test_against_a_plain_elementtree_reading(jaad, jaad_zip: Path) -> None:
    """Three videos read independently with ElementTree, the way the official interface does."""
    with zipfile.ZipFile(jaad_zip) as z:
        for vid in ("video_0001", "video_0061", "video_0227"):
            root = ET.fromstring(z.read(f"JAAD-master/annotations/{vid}.xml"))
            rows, labels, occ = [], [], []
            for track in root.findall("track"):
                for b in track.findall("box"):
                    rows.append([float(b.get(k)) for k in ("xtl", "ytl", "xbr", "ybr")] + [int(b.get("frame"))])
                    labels.append(track.get("label"))
                    occ.append(b.find("attribute[@name='occlusion']").text)
            v = jaad.video(vid)
            rows = np.array(rows)
            np.testing.assert_array_equal(v.boxes.ltrb_px, rows[:, :4])
            np.testing.assert_array_equal(v.boxes.frame, rows[:, 4])
            assert [("pedestrian", "ped", "people")[i] for i in v.boxes.label] == labels
            assert [("none", "part", "full")[i] for i in v.boxes.occlusion] == occ
            vroot = ET.fromstring(z.read(f"JAAD-master/annotations_vehicle/{vid}_vehicle.xml"))
            names = ("moving_fast", "moving_slow", "accelerating", "decelerating", "stopped")
            assert [names[a] for a in v.action] == [f.get("action") for f in vroot.findall("frame")]


def test_traffic_files_against_elementtree(jaad, jaad_zip: Path) -> None:
    """Traffic context of a few videos, read independently with ElementTree."""
    with zipfile.ZipFile(jaad_zip) as z:
        for vid in ("video_0002", "video_0020", "video_0062", "video_0227"):
            root = ET.fromstring(z.read(f"JAAD-master/annotations_traffic/{vid}_traffic.xml"))
            frames = root.findall("frame")
            v = jaad.video(vid)
            assert v.road_type == root.findtext("road_type")
            for name in ("ped_crossing", "ped_sign", "stop_sign"):
                assert getattr(v, name).tolist() == [f.get(name) == "1" for f in frames]
            lights = [("n/a", "red", "green")[c] for c in v.traffic_light]
            assert lights == [f.get("traffic_light") for f in frames]


def test_the_shared_zip_passes_fetch_verification(jaad_zip: Path) -> None:
    info = verify_jaad_zip(jaad_zip)
    assert info["n_videos"] == 220 and info["root"] == "JAAD-master/" and len(info["sha256"]) == 64
