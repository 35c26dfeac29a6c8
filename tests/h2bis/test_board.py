"""h2bis.board: where a deployment's twin put the board, the one answer the twin's codels, the
report and the Foxglove view share."""

from __future__ import annotations

import threading
from types import SimpleNamespace

import numpy as np
import pytest

from codels.twin.codels import place_board_at_pose
from genomz.deploy import load
from h2bis.board import BoardParams, at_pose, twin_board
from h2bis.report.report import true_board

MOVED = ["component.twin.params.board_pose=[2.5, 0.5, 0.3]",
         "component.twin.drivers.world.board.stiffness_n_per_m=3000.0"]


def test_the_twins_board_is_its_driver_settings_moved_to_its_pose():
    board = twin_board(load("deploy/blackboard.toml", MOVED))
    assert board.surface_center_m == pytest.approx((2.5, 0.5, 1.2))  # the height the settings give
    assert board.yaw_rad == pytest.approx(0.3)
    assert board.stiffness_n_per_m == 3000.0
    assert board.width_m == BoardParams().width_m


def test_without_a_twin_the_board_is_the_default_one():
    assert twin_board(None) == BoardParams()
    assert twin_board(load("deploy/demo.toml")) == BoardParams()


def test_the_twin_puts_the_board_where_the_report_believes_it_is():
    deployment = load("deploy/blackboard.toml", MOVED)
    world = deployment.components["twin"].drivers["world"]
    placed = []
    twin = SimpleNamespace(board=BoardParams(**world["board"]), place_board=placed.append)
    driver = SimpleNamespace(world=SimpleNamespace(lock=threading.Lock(), twin=twin))
    place_board_at_pose(SimpleNamespace(board_pose=deployment.components["twin"].params["board_pose"]), driver)
    assert placed == [twin_board(deployment)]
    reported = true_board(deployment)
    assert np.allclose(reported.point_m, placed[0].surface_center_m)
    assert np.allclose(-reported.normal, placed[0].normal_into_board())


def test_a_board_moved_to_a_pose_keeps_its_height_and_surface():
    board = BoardParams(surface_center_m=(1.0, 2.0, 0.9), friction=0.5)
    moved = at_pose(board, [3.0, -1.0, 0.2])
    assert (moved.surface_center_m, moved.yaw_rad, moved.friction) == ((3.0, -1.0, 0.9), 0.2, 0.5)
