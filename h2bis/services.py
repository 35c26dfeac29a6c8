"""The inputs of a service that more than its declaration reads: GoAndWrite's.

The supervisor's declaration offers GoAndWrite with them; the Foxglove view takes a mission's
defaults from them (what the deployment's ``[mission] args`` leave out).
"""

from genomz.model import Field
from genomz.types import Array, Float, Str

__all__ = ["GO_AND_WRITE_INPUTS"]

GO_AND_WRITE_INPUTS = {
    "message": Field(Str(max_length=200), "LAAS", "what to write"),
    "board": Field(Array(Float(), size=3), [2.0, 0.0, 0.0],
                   "the believed board: surface centre x, y (m, world) and yaw of its inward normal (rad)"),
    "board_height_m": Field(Float(minimum=0.0, maximum=3.0), 1.2, "height of the board's surface centre, m"),
    "letter_height_m": Field(Float(minimum=0.005, maximum=0.3), 0.05, "capital height, m"),
    "force_n": Field(Float(minimum=0.5, maximum=20.0), 5.0, "f*, the writing force, N"),
    "writing_speed_mps": Field(Float(minimum=0.001, maximum=0.1), 0.02, "pen speed along the strokes, m/s"),
    "contact_speed_mps": Field(Float(minimum=0.001, maximum=0.05), 0.01, "pen speed when contact may come, m/s"),
    "board_uncertainty_m": Field(Float(minimum=0.0, maximum=0.5), 0.05, "the believed board is right within, m"),
    "board_uncertainty_rad": Field(Float(minimum=0.0, maximum=0.5), 0.0873, "... and within, rad"),
    "mission_file": Field(Str(), "deploy/missions/blackboard.toml",
                          "the automaton (relative: to the current folder, else to the project)"),
    "approach_speed_scale": Field(Float(minimum=0.1, maximum=10.0), 1.0,
                                  "fault injection (tests, benchmarks): approaches run this much faster than planned"),
}
