"""`gridbt vision IMAGE`: JSON output, overlay, and one-line errors for bad files."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from gridbt.cli.main import main
from gridbt.hw.interfaces import Pose
from gridbt.hw.sim.render import FloorSpec, render_view
from gridbt.perception.camera import load_default

CALIB = str(Path(__file__).resolve().parents[2] / "calib" / "axis207w_160x120.yaml")
KEYS = {"lost", "reason", "points_px", "points_mm", "heading_deg", "offset_mm", "crossing",
        "quality"}


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    segs = np.array([[[0.0, -3000.0], [0.0, 3000.0]], [[-3000.0, 450.0], [3000.0, 450.0]]])
    return render_view(load_default(), Pose(20.0, 0.0, 95.0), FloorSpec(), segs, noise_std=3,
                       rng=np.random.default_rng(1))


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("ext", ["png", "bmp", "jpg"])
def test_json_on_each_format(frame, tmp_path, capsys, ext):
    path = tmp_path / f"f.{ext}"
    cv2.imwrite(str(path), frame)
    code, out, _ = run(capsys, "vision", str(path), "--calib", CALIB, "--json")
    data = json.loads(out)
    assert code == 0 and set(data) == KEYS
    assert not data["lost"] and data["reason"] is None
    assert abs(data["offset_mm"] - 20.0) <= 5 and abs(data["heading_deg"] + 5.0) <= 2
    assert data["crossing"]["seen"] and abs(data["crossing"]["distance_mm"] - 450) <= 15
    assert len(data["points_px"]) == 2 and len(data["points_mm"]) == 2


def test_without_calib_and_plain_text(frame, tmp_path, capsys):
    path = tmp_path / "f.png"
    cv2.imwrite(str(path), frame)
    code, out, _ = run(capsys, "vision", str(path), "--json")
    data = json.loads(out)
    assert code == 0 and data["points_mm"] is None and data["heading_deg"] is None
    code, out, _ = run(capsys, "vision", str(path), "--calib", CALIB)
    assert code == 0 and "heading" in out and "crossing seen" in out


def test_lost_frame(tmp_path, capsys):
    empty = render_view(load_default(), Pose(), FloorSpec(), None)
    path = tmp_path / "floor.png"
    cv2.imwrite(str(path), empty)
    code, out, _ = run(capsys, "vision", str(path), "--json")
    data = json.loads(out)
    assert code == 0 and data["lost"] and data["reason"].startswith("no tape")


def test_overlay(frame, tmp_path, capsys):
    src, ov = tmp_path / "f.png", tmp_path / "ov.png"
    cv2.imwrite(str(src), frame)
    code, _, _ = run(capsys, "vision", str(src), "--calib", CALIB, "-o", str(ov))
    img = cv2.imread(str(ov))
    assert code == 0 and img is not None and img.shape == (480, 640, 3)
    orange = np.all(np.abs(img.astype(int) - (0, 140, 255)) < 30, axis=2)
    assert orange.sum() > 20                           # the detected runs, marked orange
    code, _, err = run(capsys, "vision", str(src), "-o", str(tmp_path / "ov.nope"))
    assert code == 2 and "cannot write .nope files" in err
    code, _, err = run(capsys, "vision", str(src), "-o", str(tmp_path / "no" / "ov.png"))
    assert code == 2 and "does not exist" in err and "suffix" not in err


def _bad_files(frame: np.ndarray, d: Path) -> dict[str, bytes]:
    ok_jpg = cv2.imencode(".jpg", frame)[1].tobytes()
    ok_bmp = cv2.imencode(".bmp", frame)[1].tobytes()
    corrupt = bytearray(ok_jpg)
    corrupt[600:900] = bytes((b * 7 + 13) % 256 for b in corrupt[600:900])
    return {
        "empty.bmp": b"",
        "trunc.jpg": ok_jpg[: len(ok_jpg) // 2],
        "trunc.bmp": ok_bmp[:-500],
        "header.bmp": ok_bmp[:30],
        "garbage.jpg": b"\xff\xd8" + bytes(range(256)) * 10 + b"\xff\xd9",
        "garbage.bmp": bytes(range(256)) * 10,
        "corrupt.jpg": bytes(corrupt),
        "grey.png": cv2.imencode(".png", frame[..., 0])[1].tobytes(),
        "grey.bmp": cv2.imencode(".bmp", frame[..., 0])[1].tobytes(),
        "bgra.png": cv2.imencode(".png", cv2.cvtColor(frame, cv2.COLOR_BGR2BGRA))[1].tobytes(),
        "deep.png": cv2.imencode(".png", frame.astype(np.uint16) * 256)[1].tobytes(),
        "tiny.png": cv2.imencode(".png", frame[:8, :8])[1].tobytes(),
    }


def test_bad_files_exit_2_with_one_line(frame, tmp_path, capsys):
    for name, data in _bad_files(frame, tmp_path).items():
        path = tmp_path / name
        path.write_bytes(data)
        code, out, err = run(capsys, "vision", str(path), "--json")
        assert code == 2, name
        assert name in json.loads(out)["error"], name   # --json: the error as one object
        assert err.count("\n") == 1 and name in err, (name, err)
    code, _, err = run(capsys, "vision", str(tmp_path / "missing.png"))
    assert code == 2 and "not found" in err
    code, _, err = run(capsys, "vision", str(tmp_path))
    assert code == 2


def test_overlay_labels_stay_inside_and_apart():
    from gridbt.perception.overlay import _label

    img = np.zeros((480, 640, 3), np.uint8)
    taken: list = []
    for at in ((636, 240), (636, 244), (3, 3), (320, 478)):
        _label(img, "crossing 450 mm", at, (255, 255, 0), taken)
    for x0, y0, x1, y1 in taken:
        assert 0 <= x0 < x1 <= 640 and 0 <= y0 < y1 <= 480
    for i, a in enumerate(taken):
        for b in taken[i + 1:]:
            assert not (a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])


def test_overlay_status_line_is_on_a_band(frame, tmp_path, capsys):
    src, ov = tmp_path / "f.png", tmp_path / "ov.png"
    cv2.imwrite(str(src), frame)
    assert run(capsys, "vision", str(src), "--calib", CALIB, "-o", str(ov))[0] == 0
    band = cv2.imread(str(ov))[-20:]
    dark = np.all(band == 0, axis=2).mean()
    green = np.all(np.abs(band.astype(int) - (0, 255, 0)) < 60, axis=2).sum()
    assert dark > 0.8 and green > 50                 # black band, green text on it
