"""`gridbt vision`: run the tape detector on one image and draw what it saw."""

from __future__ import annotations

import argparse
from typing import Any

from gridbt.cli.common import EXIT_OK, check_output, emit_json
from gridbt.errors import InputError


def cmd_vision(args: argparse.Namespace) -> int:
    """Tape detection on one image file."""
    from gridbt.perception.camera import CameraModel
    from gridbt.perception.detector import detect_line
    from gridbt.perception.imagefile import load_image
    from gridbt.perception.overlay import draw_overlay

    if args.output:
        check_output("-o", args.output, ("png", "jpg", "jpeg", "bmp"))
    image = load_image(args.image)
    camera = CameraModel.load(args.calib) if args.calib else None
    obs = detect_line(image, camera)
    if args.output and not _imwrite(args.output, draw_overlay(image, obs)):
        raise InputError(f"-o {args.output}: cannot write the overlay")
    if args.json:
        emit_json(obs.to_json())
    elif obs.lost:
        print(f"lost: {obs.reason}")
    else:
        pts = "  ".join(f"({u:.1f}, {v:.1f})" for u, v in obs.points_px)
        print(f"line at {pts} px  quality {obs.quality:.2f}")
        if obs.points_mm is not None:
            mm = "  ".join(f"({x:.0f}, {y:.0f})" for x, y in obs.points_mm)
            print(f"floor {mm} mm  heading {obs.heading_deg:+.1f} deg  "
                  f"offset {obs.offset_mm:+.1f} mm")
    if not args.json and obs.crossing_seen:
        d = obs.crossing_distance_mm
        far = "" if d is None else f" {d:.0f} mm ahead"
        print(f"crossing seen{far}")
    return EXIT_OK


def _imwrite(path: str, image: Any) -> bool:
    import cv2

    try:
        return bool(cv2.imwrite(path, image))
    except cv2.error:
        return False




def add_vision(sub: Any) -> None:
    p = sub.add_parser("vision", help="detect the tape in an image file (BMP, JPEG, PNG)")
    p.add_argument("image")
    p.add_argument("--calib", metavar="CALIB", help="calibration file: floor points in mm")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("-o", "--output", metavar="OVERLAY.png", help="write an overlay image")
    p.set_defaults(func=cmd_vision)
