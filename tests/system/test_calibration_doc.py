"""docs/calibration.md, run as written: the rehearsal on synthetic images rendered by
`gridbt calib synth`, measured from its sheet, fitted, and judged against the camera the
images were rendered through. The outputs the guide quotes must be what the tools print."""

from __future__ import annotations

import glob
import math
import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

from gridbt.cli.main import main
from gridbt.perception.camera import CameraModel

ROOT = Path(__file__).resolve().parents[2]
GUIDE = (ROOT / "docs" / "calibration.md").read_text(encoding="utf-8")
TRUE = ROOT / "calib" / "axis207w_160x120.yaml"


def section(title: str) -> str:
    start = GUIDE.index(f"## {title}")
    end = GUIDE.find("\n## ", start + 1)
    return GUIDE[start:end if end > 0 else None]


def blocks(text: str, lang: str = "") -> list[str]:
    """The fenced blocks of a text with info string `lang` ("" = plain), in order."""
    out: list[str] = []
    current: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("```"):
            if current is None:
                current = [] if line[3:].strip() == lang else None
                if current is None:
                    current = ["\0skip"]
            else:
                if current[:1] != ["\0skip"]:
                    out.append("\n".join(current) + "\n")
                current = None
        elif current is not None:
            current.append(line)
    return out


def commands(text: str) -> list[list[str]]:
    return [shlex.split(line) for b in blocks(text, "sh") for line in b.splitlines()
            if line.startswith("gridbt ")]


@pytest.fixture(scope="module")
def rehearsal(tmp_path_factory):
    """Run every command of the rehearsal section in a folder like the repository root."""
    root = tmp_path_factory.mktemp("repo")
    (root / "calib").mkdir()
    shutil.copy(TRUE, root / "calib" / TRUE.name)
    outputs = []
    import os

    here = os.getcwd()
    os.chdir(root)
    try:
        import contextlib
        import io

        for argv in commands(section("Rehearse on synthetic images")):
            args = [a for arg in argv[1:] for a in (sorted(glob.glob(arg)) if "*" in arg
                                                     else [arg])]
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                code = main(args)
            outputs.append((argv, code, out.getvalue(), err.getvalue()))
    finally:
        os.chdir(here)
    return root, outputs


def test_every_rehearsal_command_succeeds(rehearsal):
    _, outputs = rehearsal
    assert [a[:3] for a, *_ in outputs] == [
        ["gridbt", "calib", "synth"], ["gridbt", "calib", "fit"], ["gridbt", "calib", "fit"],
        ["gridbt", "calib", "unproject"], ["gridbt", "calib", "unproject"]]
    for argv, code, _, err in outputs:
        assert code == 0, (argv, err)


def test_the_sheet_and_the_trial_fit_give_the_placement_the_guide_uses(rehearsal):
    _, outputs = rehearsal
    sheet = outputs[0][2]
    quoted = blocks(section("Rehearse on synthetic images"))[0]
    assert quoted.strip() in sheet                   # the guide quotes the real sheet
    corners = [(float(u), float(v), float(x), float(y)) for u, v, x, y in re.findall(
        r"pixel \(([\d.]+), ([\d.]+)\)\s+x\s+(-?[\d.]+)\s+y\s+(-?[\d.]+)", sheet)]
    assert len(corners) == 4
    m = re.search(r"first corner at pixel \(([\d.]+), ([\d.]+)\), the first row ends at "
                  r"pixel \(([\d.]+), ([\d.]+)\)", outputs[1][2])
    u0, v0, u1, v1 = map(float, m.groups())

    def measured(u, v):  # the corner a person finds at that pixel, and its tape reading
        c = min(corners, key=lambda c: math.hypot(c[0] - u, c[1] - v))
        assert math.hypot(c[0] - u, c[1] - v) < 1.0
        return c[2], c[3]

    (x, y), (x2, y2) = measured(u0, v0), measured(u1, v1)
    a = -math.degrees(math.atan2(y2 - y, x2 - x))
    final = outputs[2][0]
    i, j = final.index("--origin-mm"), final.index("--rotation-deg")
    assert (float(final[i + 1]), float(final[i + 2])) == (x, y)
    assert float(final[j + 1]) == pytest.approx(a, abs=0.05)
    assert "uncalibrated" in outputs[1][3]


def test_the_fitted_camera_matches_the_true_one(rehearsal):
    root, outputs = rehearsal
    fitted = CameraModel.load(root / "rehearsal" / "cam.yaml")
    true = CameraModel.load(TRUE)
    assert fitted.placed and not CameraModel.load(root / "rehearsal" / "trial.yaml").placed
    uv = np.stack(np.meshgrid(np.linspace(0, 159, 9), np.linspace(30, 119, 7)), -1)
    floor = true.unproject_many(uv.reshape(-1, 2))       # real floor points, 0.2-0.8 m ahead
    px = np.hypot(*(fitted.project_many(floor) - uv.reshape(-1, 2)).T)
    assert px.max() < 0.5, f"worst reprojection {px.max():.2f} px"
    near = np.hypot(*(fitted.unproject_many(uv[-3:].reshape(-1, 2)) - floor[-27:]).T)
    assert near.max() < 2.0, f"worst floor error near the robot {near.max():.1f} mm"
    fit_text = outputs[2][2]
    rms = re.search(r"RMS reprojection error (\d+\.\d+) px over 13 view", fit_text)
    assert rms and float(rms.group(1)) < 0.2      # 160x120: the corner search fits the squares
    checks = re.findall(r"pixel \((\d+), (\d+)\)\s+x\s+(-?[\d.]+)\s+y\s+(-?[\d.]+)", fit_text)
    assert [(int(u), int(v)) for u, v, *_ in checks] == [(40, 55), (80, 35), (120, 55)]
    for u, v, x, y in checks:
        tx, ty = true.unproject((float(u), float(v)))
        assert abs(float(x) - tx) < 3.0 and abs(float(y) - ty) < 3.0


def test_synth_refuses_a_board_that_does_not_fit(tmp_path, capsys):
    assert main(["calib", "synth", str(TRUE), "-o", str(tmp_path / "r"), "--board", "12x9",
                 "--square", "60"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "12x9" in err
    assert main(["calib", "synth", str(TRUE), "-o", str(tmp_path / "no" / "r")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_the_guide_quotes_what_the_tools_print(rehearsal):
    _, outputs = rehearsal
    fit_text = outputs[2][2]
    shown = blocks(section("6. Fit"))[0]
    for line in shown.strip().splitlines():
        assert line in fit_text, line
    assert "first corner at pixel (41.2, 56.4), the first row ends at pixel (116.2, 56.4)" \
        in outputs[1][2]
    got = [tuple(re.findall(r"-?[\d.]+", o[2])[:2]) for o in outputs[3:]]
    assert got == [("537.8", "-16.9"), ("536.3", "-17.1")]
    assert "(537.8, −16.9 against 536.3, −17.1)" in GUIDE
