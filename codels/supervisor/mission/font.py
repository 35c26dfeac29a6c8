"""A message as pen strokes: Hershey ``futural``, a single-stroke font (package Hershey-Fonts).

Strokes are polylines in board coordinates, metres: ``u`` along the writing direction, ``v``
up, origin at the left end of the baseline. Consecutive font segments that share an end are
joined into one polyline, so that the pen lifts only where the glyph itself lifts.
"""

from __future__ import annotations

import numpy as np
from HersheyFonts import HersheyFonts

__all__ = ["message_strokes", "stroke_length_m"]

_JOIN_TOLERANCE = 1e-9


def _font(name: str) -> HersheyFonts:
    font = HersheyFonts()
    font.load_default_font(name)
    return font


def _cap_extent(font: HersheyFonts) -> tuple[float, float]:
    """Baseline and cap-height lines in the font's own units, y pointing down (from 'H')."""
    ys = [y for stroke in font.strokes_for_text("H") for _, y in stroke]
    return max(ys), min(ys)


def message_strokes(message: str, letter_height_m: float, font: str = "futural") -> list[np.ndarray]:
    """The pen strokes that write ``message`` with capitals ``letter_height_m`` tall."""
    if letter_height_m <= 0:
        raise ValueError(f"letter height must be > 0 m, got {letter_height_m}")
    f = _font(font)
    base, cap = _cap_extent(f)
    scale = letter_height_m / (base - cap)
    polylines: list[list[tuple[float, float]]] = []
    for segment in f.strokes_for_text(message):
        points = [(x * scale, (base - y) * scale) for x, y in segment]
        if polylines and np.hypot(*np.subtract(polylines[-1][-1], points[0])) < _JOIN_TOLERANCE * max(scale, 1):
            polylines[-1].extend(points[1:])
        else:
            polylines.append(list(points))
    if not polylines:
        return []
    u0 = min(u for line in polylines for u, _ in line)
    return [np.array([(u - u0, v) for u, v in line]) for line in polylines]


def stroke_length_m(stroke: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(stroke, axis=0), axis=1)))
