"""What calibration and ranging read from disk (``calib.captures``): which files a run's inputs name, in
which order, what is skipped and why, and the views a session's target is found in."""

import dataclasses
import json

import cv2
import numpy as np
import pytest
from conftest import SHIPPED_FLEET

from calib.captures import detect_views, expand_inputs, gather_captures, quiet_opencv_warnings
from calib.config.files import load_target
from calib.errors import InputError
from calib.targets import target_geometry
from sim.calibration import write_session
from sim.rig import default_rig

BOARD = SHIPPED_FLEET / "targets" / "checkerboard-9x6.yaml"


def _touch(*paths):
    for p in paths:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"")


def test_a_directorys_own_images_and_videos_in_name_order_whatever_the_suffixs_case(tmp_path):
    d = tmp_path / "d"
    _touch(d / "b.JPG", d / "a.png", d / "c.mp4", d / "notes.txt", d / "e.Tiff", d / "sub" / "z.png")
    assert expand_inputs([str(d)]) == [d / "a.png", d / "b.JPG", d / "c.mp4", d / "e.Tiff"]


def test_globs_sorted_files_kept_as_named_and_inputs_in_their_order(tmp_path):
    _touch(tmp_path / "f2.png", tmp_path / "f1.png", tmp_path / "g.png")
    missing = tmp_path / "missing.jpg"
    got = expand_inputs([str(tmp_path / "g.png"), str(tmp_path / "f?.png"), str(missing), str(tmp_path / "[f]1.png")])
    assert got == [tmp_path / "g.png", tmp_path / "f1.png", tmp_path / "f2.png", missing, tmp_path / "f1.png"]
    assert expand_inputs([str(tmp_path / "*.bmp")]) == []  # a glob that matches nothing names nothing


def test_a_folder_whose_frames_are_only_in_subfolders_is_refused_naming_them(tmp_path):
    images = tmp_path / "images"
    _touch(images / "train" / "deep" / "a.jpg", images / "test" / "b.png", images / "empty" / "x.txt")
    with pytest.raises(InputError) as exc:
        expand_inputs([str(images)])
    assert str(exc.value) == (f"{images}: no images or videos in it, only in its subdirectories test, train: name "
                              "one (a run reads one sequence of frames)")
    many = tmp_path / "many"
    _touch(*(many / f"s{k}" / "f.png" for k in range(7)))
    with pytest.raises(InputError, match=r"subdirectories s0, s1, s2, s3, s4, \.\.\.: name one"):
        expand_inputs([str(many)])
    nothing = tmp_path / "nothing"
    _touch(nothing / "sub" / "x.txt")
    assert expand_inputs([str(nothing)]) == []  # nothing to read anywhere: said by whoever needs frames


def test_captures_say_what_could_not_be_read_and_why(tmp_path):
    deep = np.full((6, 8), 40000, np.uint16)
    cv2.imwrite(str(tmp_path / "a_deep.png"), deep)
    (tmp_path / "b_broken.png").write_bytes(b"not a png")
    (tmp_path / "c_video.mp4").write_bytes(b"")
    caps = list(gather_captures([str(tmp_path), str(tmp_path / "d_missing.png")]))
    assert [(c.name.rsplit("/", 1)[-1], c.problem) for c in caps] == [
        ("a_deep.png", None), ("b_broken.png", "not a readable image"), ("c_video.mp4", "cannot open video"),
        ("d_missing.png", "file not found")]
    assert caps[0].image.dtype == np.uint16 and np.array_equal(caps[0].image, deep)  # as stored
    grey = list(gather_captures([str(tmp_path / "a_deep.png")], imread_flags=cv2.IMREAD_COLOR))[0].image
    assert grey.shape == (6, 8, 3) and grey.dtype == np.uint8
    none = str(tmp_path / "*.bmp")
    with pytest.raises(InputError) as exc:
        list(gather_captures([none, str(tmp_path / "empty_dir_*")]))
    assert str(exc.value) == f"no images found in {none}, {tmp_path / 'empty_dir_*'}"
    with pytest.raises(InputError, match=r"^no images found in \(nothing given\)$"):  # noqa
        list(gather_captures([]))


def test_a_videos_frames_every_nth_with_their_times_and_a_cap_across_inputs(tmp_path):
    video = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
    for k in range(7):
        w.write(np.full((24, 32, 3), 30 * k, np.uint8))
    w.release()
    caps = list(gather_captures([str(video)], every=3))
    assert [(c.name, c.time_s) for c in caps] == [(f"{video}#0", 0.0), (f"{video}#3", 0.3), (f"{video}#6", 0.6)]
    assert [round(float(np.median(c.image)) / 30) for c in caps] == [0, 3, 6]  # frames 0, 3, 6 (level 30 k)
    cv2.imwrite(str(tmp_path / "still.png"), np.zeros((24, 32, 3), np.uint8))
    capped = list(gather_captures([str(video), str(tmp_path / "still.png")], max_count=8))
    assert [c.name for c in capped] == [f"{video}#{k}" for k in range(7)] + [str(tmp_path / "still.png")]
    assert len(list(gather_captures([str(video), str(tmp_path / "still.png")], max_count=5))) == 5
    assert len(list(gather_captures([str(tmp_path / "still.png"), str(video)], max_count=1))) == 1


def test_opencvs_own_log_is_kept_to_errors():
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_INFO)
    quiet_opencv_warnings()
    assert cv2.utils.logging.getLogLevel() == cv2.utils.logging.LOG_LEVEL_ERROR


@pytest.fixture(scope="module")
def board_views(tmp_path_factory):
    d = tmp_path_factory.mktemp("board")
    write_session(d, default_rig(), load_target(BOARD).model, "intrinsics", 3, np.random.default_rng(4), ss=1)
    return d


def test_views_are_the_captures_the_target_is_found_in_and_the_others_say_why_not(board_views, tmp_path):
    target = load_target(BOARD).model
    files = sorted(board_views.glob("view_*.png"))
    blank = np.full(cv2.imread(str(files[0]), cv2.IMREAD_UNCHANGED).shape, 128, np.uint8)
    cv2.imwrite(str(tmp_path / "blank.png"), blank)
    cv2.imwrite(str(tmp_path / "small.png"), cv2.imread(str(files[1]))[::2, ::2])
    inputs = [str(files[0]), str(tmp_path / "gone.png"), str(tmp_path / "small.png"), str(tmp_path / "blank.png"),
              *map(str, files[1:])]
    views, skipped, detections, size, hint = detect_views(gather_captures(inputs), target)
    h, w = blank.shape[:2]
    assert size == (w, h) and hint is None
    # a view is a session file whose 54 corners were found where the renderer put them, with their board points
    truth = {r["file"]: r for r in map(json.loads, (board_views / "truth.jsonl").read_text().splitlines())}
    assert len(views) >= 2 and {v.name for v in views} <= {str(f) for f in files}
    geo = target_geometry(target)
    for v in views:
        corners = truth[v.name.rsplit("/", 1)[-1]]["corners"]
        want = dict(zip(corners["ids"], np.asarray(corners["q_px"])))
        assert len(v.ids) == 54 and np.abs(v.q_px - [want[int(k)] for k in v.ids]).max() < 0.5
        assert np.allclose(v.p_board, geo.corners_m[[list(geo.corner_ids).index(int(k)) for k in v.ids]])
        assert v.blur_px is not None and v.blur_px > 0
    missed = [str(f) for f in files if str(f) not in {v.name for v in views}]
    assert skipped == [*({"view": m, "reason": "0 corners found, need 8"} for m in missed if m == str(files[0])),
                       {"view": str(tmp_path / "gone.png"), "reason": "file not found"},
                       {"view": str(tmp_path / "small.png"),
                        "reason": f"image size {w // 2}x{h // 2} differs from the session's {w}x{h}"},
                       {"view": str(tmp_path / "blank.png"), "reason": "0 corners found, need 8"},
                       *({"view": m, "reason": "0 corners found, need 8"} for m in missed if m != str(files[0]))]
    assert [name for name, _ in detections] == [str(files[0]), str(tmp_path / "blank.png"), *map(str, files[1:])]
    # a session in which nothing is found, with a target file that counts squares: the hint says so
    found = views[0].name
    squares = dataclasses.replace(target, targetCols=10, targetRows=7)
    views, skipped, _, _, hint = detect_views(gather_captures([found]), squares)
    assert views == [] and skipped[0]["reason"].endswith("need 8") and "targetCols/targetRows count INNER" in hint
    # found, but fewer corners than asked for: skipped, and no hint (the file counts right)
    views, skipped, _, _, hint = detect_views(gather_captures([found]), target, min_corners=55)
    assert views == [] and skipped == [{"view": found, "reason": "54 corners found, need 55"}] and hint is None


def test_inputs_add_up_in_order_and_a_name_with_glob_letters_only_is_a_file(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    _touch(a / "1.png", b / "2.png", tmp_path / "X.png")
    plain = tmp_path / "X_missing.png"  # no glob character: kept as named, to be said missing
    assert expand_inputs([str(a), str(tmp_path / "X.png"), str(b), str(plain)]) == [
        a / "1.png", tmp_path / "X.png", b / "2.png", plain]


@pytest.mark.parametrize("n, more", [(5, ""), (6, ", ...")])
def test_up_to_five_subfolders_are_named_then_an_ellipsis(tmp_path, n, more):
    root = tmp_path / "r"
    _touch(*(root / f"s{k}" / "f.png" for k in range(n)))
    with pytest.raises(InputError) as exc:
        expand_inputs([str(root)])
    assert f"subdirectories s0, s1, s2, s3, s4{more}: name one" in str(exc.value)


def test_max_count_counts_missing_files_and_images_one_each(tmp_path):
    missing = [str(tmp_path / f"m{k}.png") for k in range(3)]
    assert [c.name for c in gather_captures(missing, max_count=2)] == missing[:2]
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"i{k}.png"), np.zeros((4, 4), np.uint8))
    assert [c.name for c in gather_captures([str(tmp_path / "i*.png")], max_count=2)] == [
        str(tmp_path / "i0.png"), str(tmp_path / "i1.png")]


def test_a_video_at_one_frame_a_second_and_one_that_does_not_say_its_rate(tmp_path, monkeypatch):
    video = tmp_path / "slow.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 1, (32, 24))
    for _ in range(3):
        w.write(np.zeros((24, 32, 3), np.uint8))
    w.release()
    assert [c.time_s for c in gather_captures([str(video)])] == [0.0, 1.0, 2.0]

    class Rateless:  # a container that does not say its frame rate (OpenCV reports 0)
        def __init__(self, path):
            self.left = 2

        def isOpened(self):
            return True

        def get(self, prop):
            return 0.0

        def read(self):
            self.left -= 1
            return (self.left >= 0), np.zeros((24, 32, 3), np.uint8)

        def release(self):
            pass

    monkeypatch.setattr(cv2, "VideoCapture", Rateless)
    assert [(c.name, c.time_s) for c in gather_captures([str(video)])] == [(f"{video}#0", None), (f"{video}#1", None)]


def test_a_session_of_unreadable_files_has_no_size_views_or_hint(tmp_path):
    target = load_target(BOARD).model
    views, skipped, detections, size, hint = detect_views(gather_captures([str(tmp_path / "a.png")]), target)
    assert (views, detections, size, hint) == ([], [], None, None)
    assert skipped == [{"view": str(tmp_path / "a.png"), "reason": "file not found"}]


def test_a_view_with_exactly_the_corners_asked_for_is_taken(board_views):
    target = load_target(BOARD).model
    views = detect_views(gather_captures([str(board_views)]), target)[0]
    again, skipped, *_ = detect_views(gather_captures([views[0].name]), target, min_corners=54)
    assert len(again) == 1 and skipped == [] and again[0].p_board.shape == (54, 3) and again[0].q_px.shape == (54, 2)
