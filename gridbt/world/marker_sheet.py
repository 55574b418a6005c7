"""Sheets of a grid's node markers at true size, to print and tape down (PNG or PDF).

Pages are A4 at 300 dpi: each marker with its white margin (`MARGIN_CELLS`) inside a thin
grey cut line, and under it the node, the code, the side and which way its top must face
on the floor (world +y is north: `angle_deg` 0 puts the top to the north). The codes are
OpenCV's (`marker_bitmap`), scaled cell by cell (no resampling blur). A PDF holds every
page (bilevel: black on white, the cut line black too); a PNG is the first page, the next
ones written beside it as NAME-2.png, NAME-3.png.
Print at 100 % (no "fit to page") and check one side with a ruler.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gridbt.errors import InputError
from gridbt.world.markers import MARGIN_CELLS, MarkerSet, marker_bitmap, marker_cells

PAGE_MM = (210.0, 297.0)
DPI = 300.0
MARGIN_MM = 10.0
GAP_MM = 6.0
LABEL_MM = 8.0
_PX_MM = DPI / 25.4
#: a PDF page is black where the grey page is darker than this (the cut line, 170, too)
PDF_THRESHOLD = 200


def _facing(angle_deg: float) -> str:
    names = {0: "north", 90: "west", 180: "south", 270: "east"}
    a = angle_deg % 360.0
    k = int(round(a / 90.0)) * 90 % 360
    return names[k] if abs(a - k) < 1e-6 or abs(a - k - 360) < 1e-6 else f"{a:g} deg from north"


def sheet_pages(markers: MarkerSet) -> list[np.ndarray]:
    """The pages (grey uint8 images, A4 at 300 dpi) with every marker at true size."""
    pages: list[np.ndarray] = []
    w_px, h_px = int(round(PAGE_MM[0] * _PX_MM)), int(round(PAGE_MM[1] * _PX_MM))
    page: np.ndarray | None = None
    x = y = MARGIN_MM
    row_h = 0.0
    cells = marker_cells(markers.dictionary)
    for m in markers.markers:
        across = cells + 2 * MARGIN_CELLS
        size = m.side_mm * across / cells
        if size > PAGE_MM[0] - 2 * MARGIN_MM or size + LABEL_MM > PAGE_MM[1] - 2 * MARGIN_MM:
            raise InputError(f"marker {m.id} (node {m.node}): {m.side_mm:g} mm does not fit "
                             "on an A4 page with its margin")
        if x + size > PAGE_MM[0] - MARGIN_MM:
            x, y, row_h = MARGIN_MM, y + row_h + GAP_MM, 0.0
        if page is None or y + size + LABEL_MM > PAGE_MM[1] - MARGIN_MM:
            page = np.full((h_px, w_px), 255, np.uint8)
            pages.append(page)
            x, y, row_h = MARGIN_MM, MARGIN_MM, 0.0
        bmp = marker_bitmap(markers.dictionary, m.id, 1)            # one pixel per cell
        x0, y0 = int(round(x * _PX_MM)), int(round(y * _PX_MM))
        n = int(round(size * _PX_MM))
        # the cell under each pixel's centre
        edges = np.floor((np.arange(n) + 0.5) * across / n).astype(int).clip(0, across - 1)
        page[y0:y0 + n, x0:x0 + n] = (bmp[np.ix_(edges, edges)] * 255).astype(np.uint8)
        cv2.rectangle(page, (x0 - 1, y0 - 1), (x0 + n, y0 + n), 170, 1)
        label = f"node {m.node}  code {m.id}  {m.side_mm:g} mm  top: {_facing(m.angle_deg)}"
        scale = 0.9 if size >= 80 else 0.6
        cv2.putText(page, label, (x0, y0 + n + int(5.5 * _PX_MM)), cv2.FONT_HERSHEY_SIMPLEX,
                    scale, 0, 2, cv2.LINE_AA)
        x += size + GAP_MM
        row_h = max(row_h, size + LABEL_MM)
    return pages


def write_sheet(markers: MarkerSet, path: str | Path) -> list[Path]:
    """Write the sheet to `path` (.png or .pdf); the files written."""
    path = Path(path)
    pages = sheet_pages(markers)
    if path.suffix.lower() == ".pdf":
        # bilevel pages, CCITT G4 (lossless for black on white, a few kB a page; a grey
        # page through matplotlib took ~2 s a page): the grey cut line prints black
        from PIL import Image

        ims = [Image.fromarray(np.where(page < PDF_THRESHOLD, 0, 255).astype(np.uint8))
               .convert("1", dither=Image.Dither.NONE) for page in pages]
        try:
            ims[0].save(path, "PDF", resolution=DPI, save_all=True, append_images=ims[1:])
        except OSError as exc:
            raise InputError(f"-o {path}: could not be written ({exc.strerror or exc})"
                             ) from None
        return [path]
    out = []
    for k, page in enumerate(pages):
        p = path if k == 0 else path.with_name(f"{path.stem}-{k + 1}{path.suffix}")
        if not cv2.imwrite(str(p), page, [cv2.IMWRITE_PNG_COMPRESSION, 6]):
            raise InputError(f"-o {p}: could not be written")
        out.append(p)
    return out


__all__ = ["DPI", "PAGE_MM", "sheet_pages", "write_sheet"]
