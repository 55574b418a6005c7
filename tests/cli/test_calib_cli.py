"""`gridbt calib project` and `gridbt calib unproject`."""

from __future__ import annotations

import json
from pathlib import Path

from gridbt.cli.main import main
from gridbt.perception.camera import CameraModel

CALIB = str(Path(__file__).resolve().parents[2] / "calib" / "axis207w_160x120.yaml")


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_unproject_lab_rows(capsys):
    code, out, _ = run(capsys, "calib", "unproject", CALIB, "80", "35", "--json")
    data = json.loads(out)
    assert code == 0 and set(data) == {"x_mm", "y_mm"}
    assert abs(data["x_mm"] - 540) <= 10
    code, out, _ = run(capsys, "calib", "unproject", CALIB, "80", "55", "--json")
    assert abs(json.loads(out)["x_mm"] - 390) <= 10
    code, out, _ = run(capsys, "calib", "unproject", CALIB, "80", "55")
    assert code == 0 and out.startswith("x ") and "mm" in out


def test_project_round_trip(capsys):
    code, out, _ = run(capsys, "calib", "project", CALIB, "450", "25", "--json")
    uv = json.loads(out)
    assert code == 0 and set(uv) == {"u", "v"}
    code, out, _ = run(capsys, "calib", "unproject", CALIB, str(uv["u"]), str(uv["v"]), "--json")
    p = json.loads(out)
    assert abs(p["x_mm"] - 450) < 0.1 and abs(p["y_mm"] - 25) < 0.1


def test_no_floor_point_is_an_error_object(capsys, tmp_path):
    level = tmp_path / "level.yaml"  # looking 5° down: the top rows see above the horizon
    CameraModel.from_mount((160, 120), [[176, 0, 79.5], [0, 173, 59.5], [0, 0, 1]],
                           (50, 0, 136), 5.0).save(level)
    code, out, _ = run(capsys, "calib", "unproject", str(level), "80", "5", "--json")
    assert code == 1 and "no floor point" in json.loads(out)["error"]
    code, _, err = run(capsys, "calib", "unproject", str(level), "80", "5")
    assert code == 1 and "no floor point" in err and err.startswith("gridbt: error: ")
    code, out, _ = run(capsys, "calib", "unproject", str(level), "80", "119", "--json")
    assert code == 0 and json.loads(out)["x_mm"] > 0


def test_unproject_refuses_pixels_outside_the_image(capsys):
    for u, v in (("80", "-400"), ("160", "60"), ("-0.6", "60"), ("80", "119.6")):
        code, out, err = run(capsys, "calib", "unproject", CALIB, u, v, "--json")
        assert code == 2 and "outside the 160x120 image" in json.loads(out)["error"], (u, v)
        assert err.count("\n") == 1
    for u, v in (("-0.5", "-0.5"), ("159.5", "119.5"), ("0", "0")):
        code, _, _ = run(capsys, "calib", "unproject", CALIB, u, v, "--json")
        assert code == 0, (u, v)
    code, _, err = run(capsys, "calib", "unproject", CALIB, "nan", "3")
    assert code == 2 and "expected from" in err
    code, out, _ = run(capsys, "calib", "project", CALIB, "-500", "0", "--json")
    assert code == 1 and "behind the camera" in json.loads(out)["error"]


def test_bad_input_exit_2(capsys, tmp_path):
    code, _, err = run(capsys, "calib", "unproject", str(tmp_path / "none.yaml"), "1", "2")
    assert code == 2 and "not found" in err and err.count("\n") == 1
    bad = tmp_path / "bad.yaml"
    bad.write_text("resolution: [160, 120]\n")
    code, _, err = run(capsys, "calib", "project", str(bad), "1", "2")
    assert code == 2 and "intrinsics" in err
    code, _, err = run(capsys, "calib", "project", CALIB, "one", "2")
    assert code == 2
    code, _, err = run(capsys, "calib")
    assert code == 2
