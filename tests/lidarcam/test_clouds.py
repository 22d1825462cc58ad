"""Point-cloud readers and writers: every format, every field, every bad-input branch."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.clouds import (
    PointCloud,
    lzf_decompress,
    read_cloud,
    write_bin,
    write_pcd,
)
from lidarcam.errors import ConfigError, DataError


@pytest.fixture
def cloud(rng) -> PointCloud:
    xyz = rng.normal(size=(50, 3)) * 5
    return PointCloud(
        xyz,
        {
            "intensity": rng.uniform(0, 1, 50).astype(np.float32),
            "ring": rng.integers(0, 16, 50).astype(np.uint16),
        },
    )


@pytest.mark.parametrize("kind", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip_keeps_every_field(tmp_path, cloud, kind):
    path = write_pcd(tmp_path / f"c_{kind}.pcd", cloud, data=kind)
    back = read_cloud(path)
    np.testing.assert_allclose(back.xyz, cloud.xyz, atol=1e-5)
    assert set(back.fields) == {"intensity", "ring"}
    np.testing.assert_array_equal(back.fields["ring"], cloud.fields["ring"])
    assert back.fields["ring"].dtype == np.uint16
    np.testing.assert_allclose(back.fields["intensity"], cloud.fields["intensity"], atol=1e-6)


def test_lzf_back_references():
    # "abcabcabcabc": literal "abc" then a back reference of length 9 at distance 3.
    stream = bytes([2]) + b"abc" + bytes([(7 << 5) | 0, 0, 2])
    assert lzf_decompress(stream, 12) == b"abcabcabcabc"


def test_bin_round_trip_and_bad_size(tmp_path, cloud):
    path = write_bin(tmp_path / "c.bin", cloud)
    back = read_cloud(path)
    np.testing.assert_allclose(back.xyz, cloud.xyz, atol=1e-5)
    assert "intensity" in back.fields
    (tmp_path / "bad.bin").write_bytes(b"\0" * 20)
    with pytest.raises(DataError, match=r"bad\.bin: size 20 bytes is not a multiple of 16"):
        read_cloud(tmp_path / "bad.bin")


def test_npy_plain_and_structured(tmp_path, rng):
    arr = rng.normal(size=(10, 4))
    np.save(tmp_path / "a.npy", arr)
    back = read_cloud(tmp_path / "a.npy")
    np.testing.assert_allclose(back.xyz, arr[:, :3])
    np.testing.assert_allclose(back.fields["intensity"], arr[:, 3])
    rec = np.zeros(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("t", "f8")])
    rec["x"], rec["t"] = 1.0, 7.0
    np.save(tmp_path / "s.npy", rec)
    back = read_cloud(tmp_path / "s.npy")
    assert back.xyz[0, 0] == 1.0 and back.fields["t"][0] == 7.0
    np.save(tmp_path / "flat.npy", np.zeros(6))
    with pytest.raises(DataError, match=r"flat\.npy: expected an \(N, >=3\) array"):
        read_cloud(tmp_path / "flat.npy")


def _ply_header(fmt: str, n: int) -> str:
    return (
        f"ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\n"
        "property float z\nproperty uchar intensity\nend_header\n"
    )


def test_ply_ascii_and_binary(tmp_path):
    (tmp_path / "a.ply").write_text(_ply_header("ascii", 2) + "1 2 3 10\n4 5 6 20\n")
    back = read_cloud(tmp_path / "a.ply")
    np.testing.assert_allclose(back.xyz, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(back.fields["intensity"], [10, 20])
    rec = np.array(
        [(1, 2, 3, 10), (4, 5, 6, 20)],
        dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("i", "u1")],
    )
    (tmp_path / "b.ply").write_bytes(
        _ply_header("binary_little_endian", 2).encode() + rec.tobytes()
    )
    back = read_cloud(tmp_path / "b.ply")
    np.testing.assert_allclose(back.xyz, [[1, 2, 3], [4, 5, 6]])


def test_nonfinite_points_error_or_drop(tmp_path):
    arr = np.array([[1.0, 2, 3, 0], [np.nan, 0, 0, 0], [np.inf, 1, 1, 0]])
    np.save(tmp_path / "n.npy", arr)
    with pytest.raises(DataError, match=r"n\.npy: 2 of 3 points have NaN/inf"):
        read_cloud(tmp_path / "n.npy")
    assert len(read_cloud(tmp_path / "n.npy", nonfinite="drop")) == 1


def test_empty_missing_and_unknown(tmp_path):
    (tmp_path / "e.bin").write_bytes(b"")
    with pytest.raises(DataError, match=r"e\.bin: the cloud has no points"):
        read_cloud(tmp_path / "e.bin")
    with pytest.raises(DataError, match="point-cloud file not found"):
        read_cloud(tmp_path / "missing.pcd")
    (tmp_path / "x.xyz").write_text("1 2 3")
    with pytest.raises(DataError, match="unknown point-cloud suffix"):
        read_cloud(tmp_path / "x.xyz")
    (tmp_path / "h.pcd").write_text("VERSION 0.7\nFIELDS x y z\n")
    with pytest.raises(DataError, match=r"h\.pcd: PCD header has no DATA line"):
        read_cloud(tmp_path / "h.pcd")


def test_real_vlp16_pcd_keeps_ring():
    path = shared_path("data", "acfr_vlp16_checkerboard", "pcd", "pose1_full.pcd")
    cloud = read_cloud(path)
    assert len(cloud) == 23969
    assert cloud.fields["ring"].max() == 15


def test_bad_settings_are_config_errors_naming_the_file(tmp_path, cloud):
    path = write_bin(tmp_path / "c.bin", cloud)
    with pytest.raises(ConfigError, match=r"c\.bin: nonfinite must be 'error' or 'drop'"):
        read_cloud(path, nonfinite="keep")
    with pytest.raises(ConfigError, match=r"c\.bin: bin_fields needs 1 names"):
        read_cloud(path, bin_fields=("intensity", "time"))
    with pytest.raises(ConfigError, match=r"d\.pcd: data must be ascii, binary or"):
        write_pcd(tmp_path / "d.pcd", cloud, data="zip")
    assert not (tmp_path / "d.pcd").exists()
