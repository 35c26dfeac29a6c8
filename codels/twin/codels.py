"""Codels of the twin component, and its ``world`` driver: the PyBullet twin behind a lock.

The ``physics`` task's cycle codel is the twin's loop, every 5 ms of the genomz clock: apply
the latest wheel and joint commands (zero when the last new one is older than
``ids.cmd_timeout_s``: the twin's own watchdog, in case a component dies), step the world one
tick (``TwinParams.tick_substeps`` physics steps unless paused), publish the encoders, the F/T
sample when the sensor took a new one, and the ground truth. Stamps are the genomz clock's time.

The services (functions) run in the control context, concurrently with the physics task: every
codel that touches the world holds ``World.lock`` (PyBullet is not thread-safe).
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from codels.freshness import is_fresh, observe
from genomz.model import Throw
from h2bis.board import BoardParams, at_pose

if TYPE_CHECKING:
    from sim.twin import Twin, TwinParams

# sim.twin (PyBullet) is imported where the world is built: components/twin.py imports this
# module, and a declaration loads no heavy library.

PHYSICS_PERIOD_S = 0.005
"""The physics task's period: one twin tick (``tick_substeps`` / ``physics_rate_hz``)."""
NO_FT_STAMP = -1.0


class World:
    """The driver of slot ``world``: a :class:`~sim.twin.Twin` and the lock its users hold."""

    def __init__(self, twin: Twin) -> None:
        self.twin = twin
        self.lock = threading.RLock()

    def close(self) -> None:
        with self.lock:
            self.twin.close()


# -- the driver factory: deployment settings -> TwinParams -> World ---------------------------

def world(ctx) -> World:
    """Driver kind ``pybullet``: a twin built from the driver settings (:func:`twin_params`)."""
    from sim.twin import Twin
    params = twin_params(ctx.settings)
    tick_s = params.tick_substeps / params.physics_rate_hz
    if abs(tick_s - PHYSICS_PERIOD_S) > 1e-12:
        raise ValueError(f"twin tick is {tick_s * 1e3:g} ms, the physics task runs every "
                         f"{PHYSICS_PERIOD_S * 1e3:g} ms (tick_substeps / physics_rate_hz must match)")
    ctx.log(f"twin: seed {params.seed}, {params.physics_rate_hz} Hz physics, board at "
            f"{params.board.surface_center_m}")
    return World(Twin(params))


def twin_params(settings: Mapping[str, Any]) -> TwinParams:
    """TwinParams from driver settings: keys are TwinParams fields; a nested-parameter field
    (``board``, ``force_sensor``, ``wheel_encoders``, ``odometry_errors``, ``arm_encoders``)
    takes a table of its own fields; lists become tuples. Unknown keys are refused by name."""
    from sim.twin import TwinParams
    return _replaced(TwinParams(), settings, "twin")


def _replaced(base: Any, settings: Mapping[str, Any], where: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(base)}
    changes = {}
    for key, value in settings.items():
        if key not in fields:
            raise ValueError(f"{where}: unknown setting {key!r} (known: {', '.join(sorted(fields))})")
        current = getattr(base, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, Mapping):
                raise ValueError(f"{where}.{key}: expected a table of {type(current).__name__} fields")
            changes[key] = _replaced(current, value, f"{where}.{key}")
        else:
            changes[key] = tuple(value) if isinstance(value, list) else value
    return dataclasses.replace(base, **changes)


# -- the physics task ----------------------------------------------------------------------

def physics_cycle(ids, port, driver, clock) -> None:
    """Commands in, one tick, sensors and truth out."""
    now_s = clock.now_s()
    with driver.world.lock:
        twin = driver.world.twin
        _apply_commands(ids, port, twin, now_s)
        twin.tick()
        _publish_sensors(ids, port, twin, now_s)
        port.truth.write(_truth(twin, now_s))


def _apply_commands(ids, port, twin: Twin, now_s: float) -> None:
    wheel, joint = port.wheel_cmd.read(), port.joint_cmd.read()
    ids.wheel_cmd_seq, ids.wheel_cmd_seen_s = observe(wheel, ids.wheel_cmd_seq, ids.wheel_cmd_seen_s, now_s)
    ids.joint_cmd_seq, ids.joint_cmd_seen_s = observe(joint, ids.joint_cmd_seq, ids.joint_cmd_seen_s, now_s)
    if is_fresh(ids.wheel_cmd_seen_s, now_s, ids.cmd_timeout_s):
        twin.set_wheel_speeds(wheel.value["right_rad_s"], wheel.value["left_rad_s"])
    else:
        twin.set_wheel_speeds(0.0, 0.0)
    if is_fresh(ids.joint_cmd_seen_s, now_s, ids.cmd_timeout_s):
        twin.set_joint_speeds(joint.value["speeds_rad_s"])
    else:
        twin.set_joint_speeds((0.0,) * 6)


def _publish_sensors(ids, port, twin: Twin, now_s: float) -> None:
    wheels = twin.read_wheel_angles()
    port.wheel_encoders.write({"right_rad": wheels.right_rad, "left_rad": wheels.left_rad,
                               "stamp_s": now_s})
    port.arm_encoders.write({"angles_rad": list(twin.read_joint_angles().angles_rad), "stamp_s": now_s})
    ft = twin.read_wrench()
    if ft.stamp_s != ids.ft_stamp_s:
        ids.ft_stamp_s = ft.stamp_s
        port.ft_raw.write({"force_n": list(ft.force_n), "torque_nm": list(ft.torque_nm), "stamp_s": now_s})


def _truth(twin: Twin, now_s: float) -> dict:
    pen_position, pen_quaternion = twin.true_pen_tip_pose()
    return {"base": twin.true_base_pose().tolist(), "pen_position": pen_position.tolist(),
            "pen_quaternion": pen_quaternion.tolist(),
            "contact_force_n": twin.true_contact_force_vector_n().tolist(), "stamp_s": now_s}


# -- services ------------------------------------------------------------------------------

def reset(ids, driver) -> None:
    """Rebuild the world as the settings made it (time 0); the board stays where it is."""
    with driver.world.lock:
        driver.world.twin.reset()
        ids.ft_stamp_s = NO_FT_STAMP


def place_board(input, driver) -> None:
    """Replace the board by one with the given pose and surface."""
    board = BoardParams(surface_center_m=(input.x_m, input.y_m, input.z_m), yaw_rad=input.yaw_rad,
                        width_m=input.width_m, height_m=input.height_m, thickness_m=input.thickness_m,
                        stiffness_n_per_m=input.stiffness_n_per_m,
                        damping_n_s_per_m=input.damping_n_s_per_m, friction=input.friction)
    with driver.world.lock:
        driver.world.twin.place_board(board)


def place_board_at_pose(ids, driver) -> None:
    """Task start: the board at ``ids.board_pose`` ``[x, y, yaw]``, if given (height and surface
    kept)."""
    if ids.board_pose is None:
        return
    with driver.world.lock:
        twin = driver.world.twin
        twin.place_board(at_pose(twin.board, ids.board_pose))


def pause(driver) -> None:
    with driver.world.lock:
        driver.world.twin.pause()


def resume(driver) -> None:
    with driver.world.lock:
        driver.world.twin.resume()


def step(input, output, driver) -> None:
    """Advance a paused world by ``input.ticks`` ticks now."""
    with driver.world.lock:
        twin = driver.world.twin
        if not twin.paused:
            raise Throw("not_paused")
        twin.step(input.ticks * twin.params.tick_substeps)
        output.time_s = twin.time_s


def get_time(output, driver, clock) -> None:
    with driver.world.lock:
        twin = driver.world.twin
        output.time_s = twin.time_s
        output.physics_steps = twin.physics_steps
        output.paused = twin.paused
    output.clock_s = clock.now_s()


def board_defaults() -> BoardParams:
    """The board of the default parameters: PlaceBoard's input defaults."""
    return BoardParams()
