"""Codels of the demo component: a point moving on a line (GenoM's tutorial).

Positions in metres, speeds in metres per second; one step of ``speed * period`` per cycle
of the ``motion`` task.
"""

from __future__ import annotations

from genomz.model import Throw

PERIOD_S = 0.01
"""The motion task's period; a step moves ``speed * PERIOD_S`` metres."""
MAX_POSITION_M = 10.0


def check_speed(input) -> None:
    """Validate SetSpeed: 0 < speed <= 1 m/s."""
    if not 0.0 < input.speed <= 1.0:
        raise Throw("bad_speed", speed=input.speed)


def publish_initial(ids, port) -> None:
    """Task start: make the Mobile port readable from launch on."""
    port.Mobile.write({"position": ids.position, "speed": 0.0})


def goto_start(ids, input) -> str:
    if abs(input.position) > MAX_POSITION_M:
        raise Throw("out_of_range", position=input.position)
    ids.goal = input.position
    return "pause::main"


def move_distance_start(ids, input) -> str:
    goal = ids.position + input.distance
    if abs(goal) > MAX_POSITION_M:
        raise Throw("out_of_range", position=goal)
    ids.goal = goal
    return "pause::main"


def move_step(ids, port, output) -> str:
    """One step towards the goal at the current speed; ends on it."""
    step = ids.speed * PERIOD_S
    error = ids.goal - ids.position
    if abs(error) <= step:
        ids.position = output.position = ids.goal
        port.Mobile.write({"position": ids.position, "speed": 0.0})
        return "ether"
    ids.position = ids.position + (step if error > 0 else -step)
    port.Mobile.write({"position": ids.position, "speed": ids.speed if error > 0 else -ids.speed})
    return "pause::main"


def stop_motion(ids, port) -> str:
    """Where an interrupted motion goes: the point halts where it is."""
    ids.goal = ids.position
    port.Mobile.write({"position": ids.position, "speed": 0.0})
    return "ether"


def stop(ids) -> None:
    ids.goal = ids.position
