"""JAAD loader on small fixtures: records, both parse paths, zip vs folder, hostile and broken XML."""

from __future__ import annotations

import re
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pasmap.datasets import load_jaad
from pasmap.datasets.jaad import BoxLabel, Occlusion, TrafficLight, VehicleAction
from pasmap.errors import DataFormatError, PasmapError

FIXTURE = Path(__file__).parent / "fixtures" / "jaad" / "JAAD-mini"

HEADER = (
    "<annotations><version>1.1</version><meta><task><id>1</id><name>{vid}</name>"
    "<size>{n}</size><original_size><width>{w}</width><height>{h}</height></original_size>"
    "<video_attributes><time_of_day>daytime</time_of_day><weather>clear</weather>"
    "<location>street</location></video_attributes></task></meta>"
)
ATTRS = (
    '<attribute name="id">{tid}</attribute><attribute name="old_id">x</attribute>'
    '<attribute name="occlusion">{occ}</attribute>'
)


def box(frame, xtl, ytl, xbr, ybr, *, occluded=0, occ="none", tid="0_9_1", extra=""):
    return (
        f'<box frame="{frame}" keyframe="1" occluded="{occluded}" outside="0" xbr="{xbr}" '
        f'xtl="{xtl}" ybr="{ybr}" ytl="{ytl}"{extra}>' + ATTRS.format(tid=tid, occ=occ) + "</box>"
    )


def annotation(tracks: str, *, vid="video_0009", n=3, w=1920, h=1080) -> str:
    return HEADER.format(vid=vid, n=n, w=w, h=h) + tracks + "</annotations>"


def vehicle(actions) -> str:
    frames = "".join(f'<frame action="{a}" id="{i}" />' for i, a in enumerate(actions))
    return f"<vehicle_info>{frames}</vehicle_info>"


def traffic(n, *, crossing=0, light="n/a", road="street") -> str:
    frames = "".join(
        f'<frame id="{i}" ped_crossing="{crossing}" ped_sign="0" stop_sign="0" traffic_light="{light}" />'
        for i in range(n)
    )
    return f"<traffic_scene><road_type>{road}</road_type>{frames}</traffic_scene>"


def write_tree(root: Path, ann: str, *, vid="video_0009", actions=None, n=3, traffic_xml=None):
    for sub in ("annotations", "annotations_vehicle", "annotations_traffic"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    (root / "annotations" / f"{vid}.xml").write_text(ann)
    acts = actions or ["stopped"] * n
    (root / "annotations_vehicle" / f"{vid}_vehicle.xml").write_text(vehicle(acts))
    (root / "annotations_traffic" / f"{vid}_traffic.xml").write_text(traffic_xml or traffic(n))
    return root


TWO_TRACKS = (
    '<track label="ped">'
    + box(0, 100, 200, 140, 300, occluded=1, occ="part", tid="0_9_1")
    + box(2, 101.5, 201, 141, 302, occluded=1, occ="full", tid="0_9_1")
    + "</track>"
    + '<track label="pedestrian">'
    + box(1, 900, 400, 1000, 600, tid="0_9_2b")
    + "</track>"
)


def test_hand_built_records(tmp_path: Path) -> None:
    root = write_tree(tmp_path, annotation(TWO_TRACKS), actions=["stopped", "moving_fast", "decelerating"])
    data = load_jaad(root)
    assert data.video_ids == ("video_0009",)
    v = data.videos[0]
    assert (v.width_px, v.height_px, v.n_frames) == (1920, 1080, 3)
    assert (v.time_of_day, v.weather, v.location, v.road_type) == (
        "daytime",
        "clear",
        "street",
        "street",
    )
    assert v.action.tolist() == [
        VehicleAction.STOPPED,
        VehicleAction.MOVING_FAST,
        VehicleAction.DECELERATING,
    ]
    assert v.track_ids == ("0_9_1", "0_9_2b")
    assert v.track_labels.tolist() == [BoxLabel.PED, BoxLabel.PEDESTRIAN]
    assert v.boxes.frame.tolist() == [0, 2, 1]
    assert v.boxes.track.tolist() == [0, 0, 1]
    assert v.boxes.label.tolist() == [BoxLabel.PED, BoxLabel.PED, BoxLabel.PEDESTRIAN]
    assert v.boxes.occlusion.tolist() == [Occlusion.PART, Occlusion.FULL, Occlusion.NONE]
    assert v.boxes.occluded.tolist() == [True, True, False]
    np.testing.assert_array_equal(
        v.boxes.ltrb_px, [[100, 200, 140, 300], [101.5, 201, 141, 302], [900, 400, 1000, 600]]
    )
    np.testing.assert_array_equal(v.boxes.height_px, [100, 101, 200])


def test_layout_does_not_change_the_records(tmp_path: Path) -> None:
    # the same document pretty-printed, attributes in reverse order, a comment in every box
    plain = write_tree(tmp_path / "plain", annotation(TWO_TRACKS))
    odd = annotation(TWO_TRACKS).replace("><", ">\n  <").replace("</box>", "<!-- c --></box>")
    odd = re.sub(
        r"<box ([^>]*)>",
        lambda m: "<box " + " ".join(reversed(m.group(1).split(" "))) + ">",
        odd,
    )
    a, b = load_jaad(plain).videos[0], load_jaad(write_tree(tmp_path / "odd", odd)).videos[0]
    for name in ("frame", "track", "label", "occlusion", "occluded", "ltrb_px"):
        np.testing.assert_array_equal(getattr(a.boxes, name), getattr(b.boxes, name))
    assert a.track_ids == b.track_ids == ("0_9_1", "0_9_2b")


def test_one_reordered_box_does_not_change_the_records(tmp_path: Path) -> None:
    # only the last box has its attributes in another order: the @* tiling must not be used
    plain = write_tree(tmp_path / "plain", annotation(TWO_TRACKS))
    text = annotation(TWO_TRACKS)
    head, _, last = text.rpartition("<box ")
    attrs, _, tail = last.partition(">")
    mixed = head + "<box " + " ".join(reversed(attrs.split(" "))) + ">" + tail
    assert mixed != text
    a, b = load_jaad(plain).videos[0], load_jaad(write_tree(tmp_path / "mixed", mixed)).videos[0]
    for name in ("frame", "track", "label", "occlusion", "occluded", "ltrb_px"):
        np.testing.assert_array_equal(getattr(a.boxes, name), getattr(b.boxes, name))


def test_non_canonical_but_valid_xml_is_read_by_the_tree_path(tmp_path: Path) -> None:
    # attributes reordered, whitespace, a comment and an escaped character: not the fast layout
    odd = (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        + HEADER.format(vid="video_0009", n=3, w=1280, h=720)
        + "\n  <!-- reviewed -->\n"
        + '<track label="ped">\n  <box ytl="10" xtl="5" xbr="15" ybr="60" frame="1" keyframe="0" '
        'outside="0" occluded="1">' + ATTRS.format(tid="a&amp;b", occ="part") + "</box>\n</track>\n</annotations>\n"
    )
    data = load_jaad(write_tree(tmp_path, odd))
    v = data.videos[0]
    assert v.width_px == 1280 and v.track_ids == ("a&b",)
    np.testing.assert_array_equal(v.boxes.ltrb_px, [[5, 10, 15, 60]])
    assert v.boxes.occlusion.tolist() == [Occlusion.PART]


def test_traffic_context(tmp_path: Path) -> None:
    root = write_tree(
        tmp_path,
        annotation(""),
        traffic_xml=traffic(3, crossing=1, light="red", road="parking_lot"),
    )
    v = load_jaad(root).videos[0]
    assert v.ped_crossing.tolist() == [True] * 3 and v.ped_sign.tolist() == [False] * 3
    assert v.traffic_light.tolist() == [TrafficLight.RED] * 3
    assert v.road_type == "parking_lot" and len(v.boxes) == 0


def test_fixture_cut_from_real_files_folder_and_zip(tmp_path: Path) -> None:
    folder = load_jaad(FIXTURE)
    archive = tmp_path / "JAAD-master.zip"
    with zipfile.ZipFile(archive, "w") as z:
        for path in sorted(FIXTURE.rglob("*")):
            if path.is_file():
                z.write(path, "JAAD-master/" + path.relative_to(FIXTURE).as_posix())
    zipped = load_jaad(archive)
    assert folder.video_ids == zipped.video_ids == ("video_0004", "video_0061")
    v61 = zipped.video("video_0061")
    # values read by hand from the fixture file
    assert (v61.width_px, v61.height_px, v61.n_frames) == (1280, 720, 3)
    assert v61.track_ids == ("0_61_268", "0_61_9p", "0_61_271b")
    assert v61.boxes.ltrb_px[0].tolist() == [697.0, 391.0, 710.0, 440.0]
    assert v61.boxes.label.tolist() == [1, 1, 1, 2, 2, 2, 0, 0, 0]
    assert v61.boxes.occlusion.tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 1]
    for a, b in zip(folder.videos, zipped.videos, strict=True):
        np.testing.assert_array_equal(a.boxes.ltrb_px, b.boxes.ltrb_px)
        np.testing.assert_array_equal(a.action, b.action)
    # the split file names a video that is not present: listed, but not an error
    assert folder.splits["all_videos"]["test"] == ("video_0002",)
    assert folder.split("all_videos", "test") == ()
    assert folder.split("all_videos", "train") == ("video_0004", "video_0061")


def test_subset_and_missing_video(tmp_path: Path) -> None:
    assert load_jaad(FIXTURE, videos=["video_0061"]).video_ids == ("video_0061",)
    with pytest.raises(DataFormatError, match="video_0999"):
        load_jaad(FIXTURE, videos=["video_0999"])


def test_path_without_annotations(tmp_path: Path) -> None:
    with pytest.raises(DataFormatError, match="no JAAD annotations"):
        load_jaad(tmp_path)
    with pytest.raises(DataFormatError, match="no such file"):
        load_jaad(tmp_path / "nope.zip")
    bad = tmp_path / "bad.zip"
    bad.write_bytes(b"not a zip")
    with pytest.raises(DataFormatError, match="not a readable zip"):
        load_jaad(bad)


def test_missing_vehicle_file(tmp_path: Path) -> None:
    root = write_tree(tmp_path, annotation(TWO_TRACKS))
    (root / "annotations_vehicle" / "video_0009_vehicle.xml").unlink()
    with pytest.raises(DataFormatError, match="video_0009_vehicle.xml: missing"):
        load_jaad(root)


# ---------------------------------------------------------------------------------------------
# Hostile and broken files: a clear error naming the file and element, never a hang.

BILLION_LAUGHS = (
    '<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol">'
    + "".join(f'<!ENTITY lol{i} "{("&lol%s;" % ("" if i == 1 else i - 1)) * 10}">' for i in range(1, 10))
    + "]><annotations><version>&lol9;</version></annotations>"
)
EXTERNAL = (
    '<?xml version="1.0"?><!DOCTYPE a [<!ENTITY xxe SYSTEM "file:///etc/passwd">]><annotations>&xxe;</annotations>'
)


@pytest.mark.parametrize("document", [BILLION_LAUGHS, EXTERNAL], ids=["entity-expansion", "external-entity"])
def test_hostile_xml_is_refused_quickly(tmp_path: Path, document: str) -> None:
    root = write_tree(tmp_path, document)
    start = time.perf_counter()
    with pytest.raises(DataFormatError, match=r"video_0009\.xml.*(DOCTYPE|ENTITY|entity)"):
        load_jaad(root)
    assert time.perf_counter() - start < 5.0


def test_hostile_vehicle_file_is_refused(tmp_path: Path) -> None:
    root = write_tree(tmp_path, annotation(TWO_TRACKS))
    (root / "annotations_vehicle" / "video_0009_vehicle.xml").write_text(
        EXTERNAL.replace("annotations", "vehicle_info")
    )
    with pytest.raises(DataFormatError, match="video_0009_vehicle.xml.*DOCTYPE"):
        load_jaad(root)


def test_truncated_file(tmp_path: Path) -> None:
    text = annotation(TWO_TRACKS)
    root = write_tree(tmp_path, text[: len(text) // 2 + 37])
    with pytest.raises(DataFormatError, match=r"video_0009\.xml: malformed XML.*line 1"):
        load_jaad(root)


def test_mismatched_tag(tmp_path: Path) -> None:
    root = write_tree(tmp_path, annotation(TWO_TRACKS).replace("</track>", "</trak>", 1))
    with pytest.raises(DataFormatError, match=r"malformed XML near <trak>"):
        load_jaad(root)


def test_missing_attribute(tmp_path: Path) -> None:
    tracks = '<track label="ped">' + box(0, 1, 2, 3, 40).replace(' ytl="2"', "") + "</track>"
    with pytest.raises(
        DataFormatError,
        match=r"video_0009\.xml: <box> #0 \(frame='0'\) of track '0_9_1' is missing attribute 'ytl'",
    ):
        load_jaad(write_tree(tmp_path, annotation(tracks)))


def test_negative_height(tmp_path: Path) -> None:
    tracks = '<track label="ped">' + box(0, 1, 2, 3, 40) + box(1, 10, 300, 20, 250) + "</track>"
    with pytest.raises(
        DataFormatError,
        match=r'video_0009\.xml: <box frame="1"> of track \'0_9_1\' has non-positive height',
    ):
        load_jaad(write_tree(tmp_path, annotation(tracks)))


def test_bad_values_are_named(tmp_path: Path) -> None:
    cases = {
        "occlusion": (
            '<track label="ped">' + box(0, 1, 2, 3, 40, occ="most") + "</track>",
            "occlusion",
        ),
        "number": (
            '<track label="ped">' + box(0, "1,5", 2, 3, 40) + "</track>",
            "'xtl' is not a number",
        ),
        "frame": (
            '<track label="ped">' + box(7, 1, 2, 3, 40) + "</track>",
            'frame="7".*outside 0..2',
        ),
        "label": ('<track label="car">' + box(0, 1, 2, 3, 40) + "</track>", "label 'car'"),
    }
    for name, (tracks, message) in cases.items():
        root = write_tree(tmp_path / name, annotation(tracks))
        with pytest.raises(DataFormatError, match=message):
            load_jaad(root)


def test_vehicle_file_errors(tmp_path: Path) -> None:
    root = write_tree(tmp_path / "a", annotation(TWO_TRACKS), actions=["stopped", "flying", "stopped"])
    with pytest.raises(DataFormatError, match="video_0009_vehicle.xml: <frame id=\"1\"> has action='flying'"):
        load_jaad(root)
    root = write_tree(tmp_path / "b", annotation(TWO_TRACKS), actions=["stopped", "stopped"])
    with pytest.raises(DataFormatError, match="video_0009_vehicle.xml: no <frame> for 1 of 3 frames"):
        load_jaad(root)


def test_missing_meta_element(tmp_path: Path) -> None:
    text = annotation(TWO_TRACKS).replace("<size>3</size>", "")
    with pytest.raises(DataFormatError, match=r"video_0009\.xml: missing element <size>"):
        load_jaad(write_tree(tmp_path, text))


def test_errors_are_value_errors() -> None:
    assert issubclass(DataFormatError, PasmapError) and issubclass(PasmapError, ValueError)


# ---------------------------------------------------------------------------------------------
# Cache.


def test_cache_round_trip_and_invalidation(tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    shutil.copytree(FIXTURE, data_dir)
    cache = tmp_path / "cache"
    before = sorted(p.relative_to(data_dir) for p in data_dir.rglob("*"))
    first = load_jaad(data_dir, cache=True, cache_dir=cache)
    files = list(cache.glob("*.npz"))
    assert len(files) == 1
    second = load_jaad(data_dir, cache=True, cache_dir=cache)
    assert second.video_ids == first.video_ids and second.splits == first.splits
    for a, b in zip(first.videos, second.videos, strict=True):
        assert (a.track_ids, a.width_px, a.road_type, a.weather) == (
            b.track_ids,
            b.width_px,
            b.road_type,
            b.weather,
        )
        np.testing.assert_array_equal(a.boxes.ltrb_px, b.boxes.ltrb_px)
        np.testing.assert_array_equal(a.boxes.label, b.boxes.label)
        np.testing.assert_array_equal(a.traffic_light, b.traffic_light)
    # nothing was written beside the data
    assert sorted(p.relative_to(data_dir) for p in data_dir.rglob("*")) == before
    # the cache is plain npz: readable without pickle
    with np.load(files[0], allow_pickle=False) as z:
        assert "box_ltrb_px" in z.files
    # change the source: the cache must not be used
    path = data_dir / "annotations" / "video_0061.xml"
    path.write_text(path.read_text().replace('xtl="697.0"', 'xtl="696.0"', 1))
    third = load_jaad(data_dir, cache=True, cache_dir=cache)
    assert third.video("video_0061").boxes.ltrb_px[0, 0] == 696.0


def test_damaged_cache_is_rebuilt(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    load_jaad(FIXTURE, cache=True, cache_dir=cache)
    (file,) = cache.glob("*.npz")
    file.write_bytes(b"garbage")
    assert load_jaad(FIXTURE, cache=True, cache_dir=cache).video_ids == ("video_0004", "video_0061")


def test_doctype_in_utf16_is_refused(tmp_path: Path) -> None:
    # a byte scan for "<!DOCTYPE" cannot see it in UTF-16; the parsed document's info must
    root = write_tree(tmp_path, annotation(TWO_TRACKS))
    path = root / "annotations" / "video_0009.xml"
    path.write_bytes(
        ('<?xml version="1.0" encoding="utf-16"?><!DOCTYPE annotations [<!ENTITY e "x">]>').encode("utf-16")
        + annotation(TWO_TRACKS).encode("utf-16")[2:]  # without a second byte-order mark
    )
    with pytest.raises(DataFormatError, match=r"video_0009\.xml: refusing .*DOCTYPE annotations"):
        load_jaad(root)


def test_undefined_entity_and_deep_nesting_are_malformed(tmp_path: Path) -> None:
    entity = annotation(TWO_TRACKS).replace("<version>1.1</version>", "<version>&v;</version>")
    with pytest.raises(DataFormatError, match=r"video_0009\.xml: malformed XML.*'v' not defined"):
        load_jaad(write_tree(tmp_path / "a", entity))
    deep = annotation("<x>" * 300 + "</x>" * 300)  # libxml2's limit without huge_tree: 256
    with pytest.raises(DataFormatError, match=r"video_0009\.xml: malformed XML.*[Ee]xcessive depth"):
        load_jaad(write_tree(tmp_path / "b", deep))


def test_errors_in_traffic_file_name_file_and_frame(tmp_path: Path) -> None:
    bad = traffic(3).replace('id="1" ped_crossing="0"', 'id="1" ped_crossing="2"')
    with pytest.raises(DataFormatError, match=r"video_0009_traffic\.xml: <frame id=\"1\"> has ped_crossing='2'"):
        load_jaad(write_tree(tmp_path / "a", annotation(TWO_TRACKS), traffic_xml=bad))
    twice = traffic(3).replace('<frame id="2"', '<frame id="1"')
    with pytest.raises(DataFormatError, match=r'_traffic\.xml: <frame id="1"> appears twice'):
        load_jaad(write_tree(tmp_path / "b", annotation(TWO_TRACKS), traffic_xml=twice))


def test_cli_reports_a_hostile_file_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from pasmap.cli import main

    root = write_tree(tmp_path / "data", BILLION_LAUGHS)
    status = main(["reproduce", "landmarks", "--jaad", str(root), "--no-cache", "--quiet"])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1
    assert "video_0009.xml" in err and "DOCTYPE" in err and "Traceback" not in err
