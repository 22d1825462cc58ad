"""Helpers of the cloud fuzz tests: valid files of every kind, a reference LZF compressor,
and the one outcome check (a clean LidarcamError naming the file, or a cloud that passes the
reader's invariants)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np

from lidarcam.clouds import PointCloud, read_cloud, write_bin, write_pcd
from lidarcam.errors import LidarcamError


def lzf_compress(data: bytes) -> bytes:
    """A small greedy LZF compressor (back references up to 8192 back, 264 long)."""
    out, literal, table = bytearray(), bytearray(), {}
    i, n = 0, len(data)

    def flush():
        for k in range(0, len(literal), 32):
            chunk = literal[k : k + 32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
        literal.clear()

    while i < n:
        key = data[i : i + 3]
        ref = table.get(key) if len(key) == 3 else None
        table[key] = i
        if ref is not None and 0 < i - ref <= 8192:
            length = 3
            while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            d, code = i - ref - 1, length - 2
            if code < 7:
                out += bytes([(code << 5) | (d >> 8), d & 0xFF])
            else:
                out += bytes([(7 << 5) | (d >> 8), code - 7, d & 0xFF])
            i += length
        else:
            literal.append(data[i])
            i += 1
    flush()
    return bytes(out)


def sample_cloud(rng: np.random.Generator, n: int = 20) -> PointCloud:
    xyz = rng.normal(size=(n, 3)) * 10
    return PointCloud(
        xyz,
        {
            "intensity": rng.uniform(0, 255, n).astype(np.float32),
            "ring": rng.integers(0, 16, n).astype(np.uint16),
        },
    )


def write_ply(path: Path, cloud: PointCloud, fmt: str = "ascii") -> Path:
    header = (
        f"ply\nformat {fmt} 1.0\ncomment lidarcam test\nelement vertex {len(cloud)}\n"
        "property float x\nproperty float y\nproperty float z\nproperty float intensity\n"
        "property ushort ring\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n"
    )
    xyz = cloud.xyz.astype(np.float32)
    if fmt == "ascii":
        rows = [
            f"{x!r} {y!r} {z!r} {i!r} {r}"
            for (x, y, z), i, r in zip(
                xyz.tolist(),
                cloud.fields["intensity"].tolist(),
                cloud.fields["ring"].tolist(),
                strict=True,
            )
        ]
        path.write_bytes((header + "\n".join(rows) + "\n3 0 1 2\n").encode())
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        rec = np.empty(
            len(cloud),
            dtype=[(c, order + t) for c, t in zip("xyzir", ["f4"] * 4 + ["u2"], strict=True)],
        )
        rec["x"], rec["y"], rec["z"] = xyz.T
        rec["i"], rec["r"] = cloud.fields["intensity"], cloud.fields["ring"]
        face = struct.pack(order + "Biii", 3, 0, 1, 2)
        path.write_bytes(header.encode() + rec.tobytes() + face)
    return path


def write_compressed_pcd(path: Path, cloud: PointCloud) -> Path:
    """A binary_compressed PCD with real back references (write_pcd writes literals only)."""
    write_pcd(path, cloud, data="binary_compressed")
    raw = path.read_bytes()
    head, body = raw.split(b"DATA binary_compressed\n", 1)
    _, raw_size = struct.unpack("<II", body[:8])
    from lidarcam.lzf import lzf_decompress

    plain = lzf_decompress(body[8:], raw_size)
    comp = lzf_compress(plain)
    path.write_bytes(
        head + b"DATA binary_compressed\n" + struct.pack("<II", len(comp), raw_size) + comp
    )
    return path


def valid_files(folder: Path, rng: np.random.Generator, n: int = 20) -> dict[str, Path]:
    """One valid file per input kind, from one cloud of ``n`` points."""
    cloud = sample_cloud(rng, n)
    folder.mkdir(parents=True, exist_ok=True)
    files = {
        f"pcd_{k}": write_pcd(folder / f"v_{k}.pcd", cloud, data=k)
        for k in ("ascii", "binary", "binary_compressed")
    }
    files["pcd_lzf"] = write_compressed_pcd(folder / "v_lzf.pcd", cloud)
    for fmt in ("ascii", "binary_little_endian", "binary_big_endian"):
        files[f"ply_{fmt}"] = write_ply(folder / f"v_{fmt}.ply", cloud, fmt)
    files["bin"] = write_bin(folder / "v.bin", cloud)
    arr = np.hstack([cloud.xyz, cloud.fields["intensity"][:, None]])
    np.save(folder / "v.npy", arr)
    files["npy"] = folder / "v.npy"
    rec = np.zeros(len(cloud), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<f8")])
    rec["x"], rec["y"], rec["z"] = cloud.xyz.T
    np.save(folder / "s.npy", rec)
    files["npy_structured"] = folder / "s.npy"
    return files


def declared_points(path: Path) -> int | None:
    """The point count the (possibly mutated) file declares, where it can be read simply."""
    raw = path.read_bytes()
    suffix = path.suffix
    if suffix == ".pcd":
        m = re.search(rb"^POINTS (\d+)\s*$", raw, re.MULTILINE)
        return int(m.group(1)) if m else None
    if suffix == ".ply":
        m = re.search(rb"^element vertex (\d+)\s*$", raw, re.MULTILINE)
        return int(m.group(1)) if m else None
    if suffix == ".bin":
        return len(raw) // 16
    return None


def check_outcome(path: Path, nonfinite: str = "error") -> PointCloud | None:
    """Read ``path``: either a LidarcamError whose one-line message names the file, or a
    cloud passing the reader's invariants (finite float64 (N, 3) xyz, fields of length N,
    N = the declared count). Any other exception propagates and fails the test."""
    try:
        cloud = read_cloud(path, nonfinite=nonfinite)
    except LidarcamError as exc:
        message = str(exc)
        assert path.name in message, message
        assert "\n" not in message, message
        return None
    n = len(cloud)
    assert cloud.xyz.dtype == np.float64 and cloud.xyz.shape == (n, 3)
    assert np.isfinite(cloud.xyz).all() and n > 0
    for name, values in cloud.fields.items():
        assert values.shape == (n,), (name, values.shape)
    declared = declared_points(path)
    if declared is not None and nonfinite == "error":
        assert n == declared, (n, declared)
    return cloud
