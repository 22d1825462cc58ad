"""lidarcam.datasets.sim: the checkerboard-capture simulator.

Public API::

    from lidarcam.datasets.sim import SimSettings, simulate_captures, read_ground_truth

    settings = SimSettings(lidar="vlp16", camera="fisheye", n_poses=8, seed=1)
    result = simulate_captures(settings, "out/sim")   # a capture folder + ground truth
    truth = read_ground_truth(result.out_dir)         # T_cam_lidar, per-pose board poses

    scene = simulate_scene(settings)                  # the same captures, in memory

Modules: ``settings`` (SimSettings, random streams), ``lidar_models`` (data-sheet scan
patterns), ``raycast`` (planar scene, ray casting), ``scene`` (extrinsic, room, board poses),
``sweep`` (one LiDAR sweep), ``render`` (camera images), ``simulator`` (runs and files),
``moving`` (a moving plate: skewed sweeps with per-point times, for motion compensation),
``cli`` (``lidarcam simulate``).

The names load on first use (:pep:`562`): the ``lidarcam simulate`` parser imports this
package, and ``lidarcam --help`` must not pay for importing scipy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from lidarcam.lazy import lazy_exports

if TYPE_CHECKING:
    from lidarcam.datasets.sim.lidar_models import (
        LIDAR_MODELS,
        LidarModel,
        get_lidar_model,
        scan_directions,
    )
    from lidarcam.datasets.sim.moving import (
        MovingScene,
        MovingSettings,
        MovingSweep,
        simulate_moving,
        simulate_moving_scene,
    )
    from lidarcam.datasets.sim.render import default_camera
    from lidarcam.datasets.sim.scene import count_board_rings, sample_board_poses
    from lidarcam.datasets.sim.settings import ACFR_BOARD, SimSettings
    from lidarcam.datasets.sim.simulator import (
        SimCapture,
        SimResult,
        SimScene,
        Simulation,
        read_ground_truth,
        simulate_captures,
        simulate_scene,
    )
    from lidarcam.datasets.sim.sweep import simulate_sweep

_HOMES = {
    "LIDAR_MODELS": "lidar_models",
    "LidarModel": "lidar_models",
    "get_lidar_model": "lidar_models",
    "scan_directions": "lidar_models",
    "MovingScene": "moving",
    "MovingSettings": "moving",
    "MovingSweep": "moving",
    "simulate_moving": "moving",
    "simulate_moving_scene": "moving",
    "default_camera": "render",
    "count_board_rings": "scene",
    "sample_board_poses": "scene",
    "ACFR_BOARD": "settings",
    "SimSettings": "settings",
    "SimCapture": "simulator",
    "SimResult": "simulator",
    "SimScene": "simulator",
    "Simulation": "simulator",
    "read_ground_truth": "simulator",
    "simulate_captures": "simulator",
    "simulate_scene": "simulator",
    "simulate_sweep": "sweep",
}

__all__ = [
    "ACFR_BOARD",
    "LIDAR_MODELS",
    "LidarModel",
    "MovingScene",
    "MovingSettings",
    "MovingSweep",
    "SimCapture",
    "SimResult",
    "SimScene",
    "SimSettings",
    "Simulation",
    "count_board_rings",
    "default_camera",
    "get_lidar_model",
    "read_ground_truth",
    "sample_board_poses",
    "scan_directions",
    "simulate_captures",
    "simulate_moving",
    "simulate_moving_scene",
    "simulate_scene",
    "simulate_sweep",
]

__getattr__, __dir__ = lazy_exports(__name__, _HOMES)
