"""Readers of the extrinsic: ``extrinsics.yaml`` (``T_cam_lidar``, the LiDAR ring
corrections) and KITTI text files (raw ``calib_velo_to_cam.txt`` with ``R:``/``T:`` lines, or
an object-benchmark calibration with a ``Tr_velo_to_cam:`` 3x4 line).

Every value is checked before it is used: numbers finite, the matrix rigid (a rotation to
1e-4, last row 0 0 0 1), the translation within :data:`MAX_TRANSLATION_M`; ring indices
integers in ``[0, limits().max_ring]``, once each, corrections within
``limits().max_ring_correction_m``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError
from lidarcam.limits import limits
from lidarcam.text_io import read_key_values, yaml_integer, yaml_numbers
from lidarcam.yaml_io import read_yaml

PathLike = str | os.PathLike
MAX_TRANSLATION_M = 1000.0  # a camera-LiDAR extrinsic further apart than this is an error
KITTI_OBJECT_KEYS = ("Tr_velo_to_cam", "Tr_velo_cam")


def read_ring_corrections(path: PathLike) -> dict[int, float] | None:
    """The LiDAR's per-ring range corrections from ``extrinsics.yaml``
    (``lidar_ring_corrections``: ``ring`` and ``correction_m`` lists, written by ``lidarcam
    calibrate``), as {ring: metres to add to its ranges}; None when the file has none (or is
    a KITTI text file).

    Raises:
        DataError: not two lists of equal length, a ring that is not an integer in
            ``[0, max_ring]`` or repeats, a correction not finite or beyond
            ``max_ring_correction_m`` (limits).
    """
    path = Path(path)
    if path.suffix == ".txt" or not path.is_file():
        return None
    data = read_yaml(path)
    doc = data.get("lidar_ring_corrections") if isinstance(data, dict) else None
    if not doc:
        return None
    where = f"{path}: lidar_ring_corrections"
    if not isinstance(doc, dict) or not all(
        isinstance(doc.get(k), list) for k in ("ring", "correction_m")
    ):
        raise DataError(f"{where} needs 'ring' and 'correction_m' lists")
    if len(doc["ring"]) != len(doc["correction_m"]):
        raise DataError(f"{where}: {len(doc['ring'])} rings, {len(doc['correction_m'])} values")
    lim = limits()
    out: dict[int, float] = {}
    for k, (ring, value) in enumerate(zip(doc["ring"], doc["correction_m"])):
        r = yaml_integer(ring, where, f"ring[{k}]", 0, lim.max_ring)
        if r in out:
            raise DataError(f"{where}: ring {r} given twice")
        c = float(yaml_numbers(value, where, f"correction_m[{k}]", size=1)[0])
        if abs(c) > lim.max_ring_correction_m:
            raise DataError(
                f"{where}: ring {r}: correction {c:g} m beyond the limit "
                f"(max_ring_correction_m = {lim.max_ring_correction_m:g})"
            )
        out[r] = c
    return out


def read_extrinsics(path: PathLike) -> np.ndarray:
    """``T_cam_lidar`` (4, 4) float64 from ``extrinsics.yaml`` (key ``T_cam_lidar``: 4 rows
    of 4 numbers) or from a KITTI text file: raw ``calib_velo_to_cam.txt`` (``R:`` 9 and
    ``T:`` 3 numbers) or an object-benchmark ``calib/*.txt`` (``Tr_velo_to_cam:`` 12 numbers,
    velo -> unrectified cam0).

    Raises:
        DataError: missing file, keys or numbers, NaN/inf, not a rigid transform, a
            translation beyond :data:`MAX_TRANSLATION_M`.
    """
    from lidarcam.geometry import check_transform

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: extrinsics file not found")
    if path.suffix == ".txt":
        T = _kitti_text(path)
    else:
        data = read_yaml(path)
        if not isinstance(data, dict) or "T_cam_lidar" not in data:
            raise DataError(f"{path}: no T_cam_lidar key (4 rows of 4 numbers)")
        T = yaml_numbers(data["T_cam_lidar"], str(path), "T_cam_lidar")
        if T.size != 16:
            raise DataError(f"{path}: T_cam_lidar must be 4 rows of 4 numbers, got {T.size}")
        T = T.reshape(4, 4)
    T = check_transform(T, f"{path}: T_cam_lidar", tol=1e-4)
    distance = float(np.linalg.norm(T[:3, 3]))
    if distance > MAX_TRANSLATION_M:
        raise DataError(
            f"{path}: T_cam_lidar: translation of {distance:g} m, more than "
            f"{MAX_TRANSLATION_M:g} m between camera and LiDAR (metres expected)"
        )
    return T


def _kitti_text(path: Path) -> np.ndarray:
    values, lines = read_key_values(path, what="extrinsics file")

    def need(key: str, size: int) -> np.ndarray:
        if values[key].size != size:
            raise DataError(
                f"{path}:{lines[key]}: {key} has {values[key].size} numbers, expected {size}"
            )
        return values[key]

    found = []
    for key in KITTI_OBJECT_KEYS:
        if key in values:
            T = np.eye(4)
            T[:3] = need(key, 12).reshape(3, 4)
            found.append(T)
            break
    if "R" in values or "T" in values:
        if not ("R" in values and "T" in values):
            raise DataError(f"{path}: KITTI raw extrinsics need both 'R:' and 'T:' lines")
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = need("R", 9).reshape(3, 3), need("T", 3)
        found.append(T)
    if not found:
        raise DataError(
            f"{path}: expected KITTI 'R:' (9 numbers) and 'T:' (3) lines, or a "
            "'Tr_velo_to_cam:' line (12 numbers)"
        )
    if len(found) == 2 and np.abs(found[0] - found[1]).max() > 1e-6:
        raise DataError(f"{path}: the 'Tr_velo_to_cam:' and 'R:'/'T:' lines disagree")
    return found[0]
