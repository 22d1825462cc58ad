"""Regression tests of issue 14 for the point-cloud readers: each bad input of the issue
(and a few more) gives one DataError naming the file and what is wrong, never another
exception, a silent shift or a huge allocation."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from cloud_files import lzf_compress, sample_cloud, write_ply

from lidarcam import limits as lim
from lidarcam.clouds import PointCloud, correct_ring_ranges, read_cloud, write_pcd
from lidarcam.errors import ConfigError, DataError
from lidarcam.lzf import lzf_decompress


@pytest.fixture(autouse=True)
def fresh_limits(monkeypatch):
    monkeypatch.setattr(lim, "_CURRENT", None)
    yield
    lim._CURRENT = None


def _pcd(fields="x y z ring", size="4 4 4 2", type_="F F F U", count="1 1 1 1", n=3, extra=""):
    return (
        f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\n{extra}"
    )


ROWS = "1 2 3 0\n4 5 6 1\n7 8 9 2\n"


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data if isinstance(data, bytes) else data.encode("latin-1"))
    return path


@pytest.mark.parametrize(
    "header, match",
    [
        (_pcd(count="0 1 1 1"), r"line 5: PCD COUNT: must be at least 1, got 0"),
        (_pcd(count="-1 1 1 1"), r"line 5: PCD COUNT: must be at least 1, got -1"),
        (_pcd(count="1 1 1"), r"line 5: PCD COUNT has 3 entries, FIELDS has 4"),
        (_pcd().replace("HEIGHT 1", "HEIGHT 0"), r"line 7: PCD HEIGHT: must be at least 1"),
        (_pcd().replace("POINTS 3", "POINTS 2"), r"PCD POINTS 2 is not WIDTH × HEIGHT = 3 × 1"),
        (_pcd().replace("POINTS 3", "POINTS -1"), r"line 9: PCD POINTS: must be at least 0"),
        (_pcd().replace("WIDTH 3", "WIDTH three"), r"line 6: PCD WIDTH: expected an integer"),
        (_pcd(size="4 4 4 3"), r"PCD field 'ring': unsupported TYPE 'U' with SIZE 3"),
        (_pcd(fields="x y z x"), r"line 2: PCD FIELDS names 'x' twice"),
        (_pcd(fields="x y z x_1", count="2 1 1 1"), r"line 2: PCD field 'x_1' appears twice"),
        (_pcd(fields="a b c d"), r"PCD has no x, y, z fields"),
        (_pcd() + "POINTS 3\n", r"line 10: PCD header repeats POINTS"),
        (_pcd().replace("FIELDS x y z ring\n", ""), r"PCD header has no FIELDS line"),
    ],
)
def test_bad_pcd_headers(tmp_path, header, match):
    path = _write(tmp_path, "h.pcd", header + "DATA ascii\n" + ROWS)
    with pytest.raises(DataError, match=r"h\.pcd: " + match):
        read_cloud(path)


def test_pcd_header_errors_without_data_line_and_non_utf8(tmp_path):
    path = _write(tmp_path, "d.pcd", _pcd() + "DATA zip\n" + ROWS)
    with pytest.raises(DataError, match=r"d\.pcd: line 10: PCD DATA must be one of ascii"):
        read_cloud(path)
    path = _write(tmp_path, "u.pcd", b"# \xff\xfe\n" + _pcd().encode() + b"DATA ascii\n")
    with pytest.raises(DataError, match=r"u\.pcd: line 1: PCD header is not UTF-8 text"):
        read_cloud(path)
    path = _write(tmp_path, "n.pcd", _pcd())
    with pytest.raises(DataError, match=r"n\.pcd: PCD header has no DATA line"):
        read_cloud(path)
    lim.set_limits(max_header_bytes=100)
    path = _write(tmp_path, "l.pcd", "# " + "x" * 200 + "\n" + _pcd() + "DATA ascii\n" + ROWS)
    with pytest.raises(DataError, match=r"l\.pcd: PCD header longer than the limit"):
        read_cloud(path)


def test_ascii_extra_value_is_an_error_naming_the_line_not_a_shift(tmp_path):
    path = _write(tmp_path, "x.pcd", _pcd() + "DATA ascii\n1 2 3 0\n4 5 6 1 9\n7 8 9 2\n")
    with pytest.raises(DataError, match=r"x\.pcd: line 12: 5 values, the PCD header declares 4"):
        read_cloud(path)
    path = _write(tmp_path, "m.pcd", _pcd() + "DATA ascii\n1 2 3 0\n4 5 6 1\n7 8 9 2\n1 1 1 1\n")
    with pytest.raises(DataError, match=r"m\.pcd: line 14: more data rows than the 3"):
        read_cloud(path)
    path = _write(tmp_path, "s.pcd", _pcd() + "DATA ascii\n1 2 3 0\n4 5 6 1\n")
    with pytest.raises(DataError, match=r"s\.pcd: PCD data has 2 rows, the header declares 3"):
        read_cloud(path)
    path = _write(tmp_path, "t.pcd", _pcd() + "DATA ascii\n1 2 3 0\n4 5 six 1\n7 8 9 2\n")
    with pytest.raises(DataError, match=r"t\.pcd: line 12: 'six' is not a number"):
        read_cloud(path)
    path = _write(tmp_path, "b.pcd", _pcd().encode() + b"DATA ascii\n1 2 3 0\n4 5 \xb56 1\n")
    with pytest.raises(DataError, match=r"b\.pcd: line 12: non-ASCII byte in the PCD data"):
        read_cloud(path)


def test_blank_lines_and_crlf_are_fine(tmp_path):
    path = _write(tmp_path, "c.pcd", (_pcd() + "DATA ascii\n1 2 3 0\n\n4 5 6 1\n7 8 9 2\n"))
    assert len(read_cloud(path)) == 3
    path = _write(tmp_path, "r.pcd", (_pcd() + "DATA ascii\n" + ROWS).replace("\n", "\r\n"))
    np.testing.assert_array_equal(read_cloud(path).fields["ring"], [0, 1, 2])


@pytest.mark.parametrize(
    "rows, match",
    [
        ("1 2 3 0\n4 5 6 70000\n7 8 9 2\n", r"field 'ring' \(uint16\): value 70000 of row 2"),
        ("1 2 3 0\n4 5 6 -1\n7 8 9 2\n", r"field 'ring' \(uint16\): value -1 of row 2"),
        (
            "1 2 3 0\n4 5 6 1.5\n7 8 9 2\n",
            r"field 'ring' \(uint16\): value 1.5 of row 2 is not an integer in \[0, 65535\]",
        ),
        ("1 2 3 0\n4 5 6 nan\n7 8 9 2\n", r"field 'ring' \(uint16\): value nan of row 2 is not an"),
        (
            "1 2 3 0\n4 5 1e39 1\n7 8 9 2\n",
            r"field 'z' \(float32\): value 1e\+39 of row 2 is beyond",
        ),
    ],
)
def test_ascii_values_out_of_their_type_range(tmp_path, rows, match):
    path = _write(tmp_path, "r.pcd", _pcd() + "DATA ascii\n" + rows)
    with pytest.raises(DataError, match=r"r\.pcd: PCD " + match):
        read_cloud(path)


def test_ascii_wide_integers_are_exact(tmp_path):
    header = _pcd(fields="x y z t", size="4 4 4 8", type_="F F F U")
    big = 2**63 + 12345
    path = _write(tmp_path, "w.pcd", header + f"DATA ascii\n1 2 3 {big}\n4 5 6 1\n7 8 9 2\n")
    assert int(read_cloud(path).fields["t"][0]) == big


def test_binary_pcd_length_must_match(tmp_path, rng):
    path = write_pcd(tmp_path / "b.pcd", sample_cloud(rng, 5), data="binary")
    raw = path.read_bytes()
    path.write_bytes(raw[:-3])
    with pytest.raises(DataError, match=r"b\.pcd: binary PCD data has 87 bytes, the header"):
        read_cloud(path)
    path.write_bytes(raw + raw[-18:])
    with pytest.raises(DataError, match=r"b\.pcd: binary PCD data has 108 bytes, 18 more than"):
        read_cloud(path)
    path.write_bytes(raw + b"\n")  # a trailing newline is not a point
    assert len(read_cloud(path)) == 5


def _compressed(header: str, payload: bytes, raw_size: int, comp_size: int | None = None):
    size = len(payload) if comp_size is None else comp_size
    return (
        header.encode() + b"DATA binary_compressed\n" + struct.pack("<II", size, raw_size) + payload
    )


def test_compressed_pcd_sizes_checked_before_allocating(tmp_path, monkeypatch):
    plain = np.arange(3 * 14, dtype=np.uint8).tobytes()  # 3 points of 4+4+4+2 bytes
    comp = lzf_compress(plain)
    path = _write(tmp_path, "c.pcd", _compressed(_pcd(), comp, 42))
    assert len(read_cloud(path, nonfinite="drop")) <= 3
    path = _write(
        tmp_path, "m1.pcd", _compressed(_pcd().replace("POINTS 3", "POINTS -1"), comp, 42)
    )
    with pytest.raises(DataError, match=r"m1\.pcd: line 9: PCD POINTS: must be at least 0"):
        read_cloud(path)
    # a raw size of 4 GB in the block, 3 points in the header: refused, nothing allocated
    path = _write(tmp_path, "4g.pcd", _compressed(_pcd(), comp, 2**32 - 1))
    with pytest.raises(DataError, match=r"4g\.pcd: binary_compressed PCD: the header declares 3"):
        read_cloud(path)
    # 4 GB declared consistently: over the points limit, then over the decompression limit
    n = 2**32 // 14
    big = _pcd().replace("WIDTH 3", f"WIDTH {n}").replace("POINTS 3", f"POINTS {n}")
    path = _write(tmp_path, "big.pcd", _compressed(big, comp, n * 14))
    with pytest.raises(DataError, match=r"big\.pcd: PCD POINTS 306783378 exceeds the limit"):
        read_cloud(path)
    lim.set_limits(max_points=10**9, max_decompressed_bytes=10**9)
    with pytest.raises(DataError, match=r"big\.pcd: .* beyond the limit max_decompressed_bytes"):
        read_cloud(path)
    path = _write(tmp_path, "cut.pcd", _compressed(_pcd(), comp, 42, comp_size=len(comp) + 10))
    with pytest.raises(DataError, match=r"cut\.pcd: binary_compressed PCD declares \d+ compr"):
        read_cloud(path)
    path = _write(tmp_path, "h.pcd", _pcd().encode() + b"DATA binary_compressed\n\x01\x00")
    with pytest.raises(DataError, match=r"h\.pcd: .* shorter than its 8-byte size header"):
        read_cloud(path)


def test_lzf_bomb_is_refused_at_the_declared_size():
    # 30,000 long back references of 264 bytes each: 7.9 MB from 90 kB
    bomb = bytes([0, 65]) + bytes([0xE0, 255, 0]) * 30_000
    with pytest.raises(DataError, match=r"LZF stream expands beyond the 1000 bytes expected"):
        lzf_decompress(bomb, 1000)
    assert lzf_decompress(bomb, 1 + 30_000 * 264) == b"A" * (1 + 30_000 * 264)
    with pytest.raises(DataError, match=r"LZF stream expands to 7920001 bytes, 8000000"):
        lzf_decompress(bomb, 8_000_000)
    with pytest.raises(DataError, match=r"back reference before the start"):
        lzf_decompress(bytes([0xE0, 1, 5]), 10)
    with pytest.raises(DataError, match=r"cut short"):
        lzf_decompress(bytes([9, 1, 2]), 10)


def test_compressed_count_fields_are_field_by_field(tmp_path):
    """binary_compressed stores each field's COUNT values of a point together (PCL)."""
    header = _pcd(fields="x y z n", size="4 4 4 4", type_="F F F F", count="1 1 1 2", n=2)
    xyz = np.array([[1, 2], [3, 4], [5, 6]], dtype="<f4")  # x of both points, then y, then z
    normal = np.array([[10, 11], [20, 21]], dtype="<f4")  # point 0: 10 11, point 1: 20 21
    plain = xyz.tobytes() + normal.tobytes()
    path = _write(tmp_path, "n.pcd", _compressed(header, lzf_compress(plain), len(plain)))
    cloud = read_cloud(path)
    np.testing.assert_array_equal(cloud.xyz, [[1, 3, 5], [2, 4, 6]])
    np.testing.assert_array_equal(cloud.fields["n"], [10, 20])
    np.testing.assert_array_equal(cloud.fields["n_1"], [11, 21])


def test_padding_fields_are_dropped(tmp_path):
    header = _pcd(fields="x y z _", size="4 4 4 1", type_="F F F U", count="1 1 1 3")
    path = _write(tmp_path, "p.pcd", header + "DATA ascii\n1 2 3 0 0 0\n4 5 6 0 0 0\n7 8 9 1 1 1\n")
    assert read_cloud(path).fields == {}


@pytest.mark.parametrize(
    "header, match",
    [
        ("element vertex\n", r"line 3: expected 'element NAME COUNT', got 'element vertex'"),
        ("element vertex -2\n", r"line 3: PLY element: must be at least 0"),
        ("element vertex 2\nproperty float\n", r"line 4: expected 'property TYPE NAME'"),
        ("element vertex 2\nproperty list uchar x\n", r"line 4: expected 'property list COUNT_"),
        ("element vertex 2\nproperty float128 x\n", r"line 4: unknown PLY property type"),
        ("element vertex 2\nproperty float x\nproperty float x\n", r"line 5: PLY property 'x' rep"),
        ("property float x\n", r"line 3: PLY property before any element"),
        ("element face 1\n", r"PLY has no leading 'vertex' element"),
        ("element vertex 2\nproperty float x\n", r"PLY vertices have no x, y, z"),
        ("element vertex 2\nbogus line\n", r"line 4: unknown PLY header line 'bogus line'"),
    ],
)
def test_bad_ply_headers(tmp_path, header, match):
    path = _write(tmp_path, "h.ply", "ply\nformat ascii 1.0\n" + header + "end_header\n1 2 3\n")
    with pytest.raises(DataError, match=r"h\.ply: " + match):
        read_cloud(path)


def test_bad_ply_files(tmp_path, rng):
    cloud = sample_cloud(rng, 4)
    path = write_ply(tmp_path / "a.ply", cloud)
    raw = path.read_bytes()
    path.write_bytes(raw.replace(b"format ascii 1.0", b"format zip 1.0"))
    with pytest.raises(DataError, match=r"a\.ply: line 2: expected 'format \{ascii\|"):
        read_cloud(path)
    path.write_bytes(raw.replace(b"format ascii 1.0\n", b""))
    with pytest.raises(DataError, match=r"a\.ply: PLY header has no format line"):
        read_cloud(path)
    path.write_bytes(raw.replace(b"comment lidarcam test", b"comment \xff"))
    with pytest.raises(DataError, match=r"a\.ply: line 3: PLY header is not UTF-8"):
        read_cloud(path)
    path.write_bytes(b"plx\n" + raw[4:])
    with pytest.raises(DataError, match=r"a\.ply: not a PLY file"):
        read_cloud(path)
    rows = raw.split(b"end_header\n")
    body = rows[1].split(b"\n")
    body[1] += b" 5"
    path.write_bytes(rows[0] + b"end_header\n" + b"\n".join(body))
    with pytest.raises(DataError, match=r"a\.ply: line 14: 6 values, the PLY header declares 5"):
        read_cloud(path)
    binary = write_ply(tmp_path / "b.ply", cloud, "binary_little_endian").read_bytes()
    (tmp_path / "b.ply").write_bytes(binary[: binary.index(b"end_header\n") + 30])
    with pytest.raises(DataError, match=r"b\.ply: binary PLY data has 19 bytes, the header"):
        read_cloud(tmp_path / "b.ply")


def test_bad_npy_files(tmp_path):
    cases = {}
    cases["empty.npy"] = b""
    np.savez(tmp_path / "z.npz", a=np.zeros((3, 3)))
    cases["zip.npy"] = (tmp_path / "z.npz").read_bytes()
    np.save(tmp_path / "ok.npy", np.ones((10, 4)))
    ok = (tmp_path / "ok.npy").read_bytes()
    cases["corrupt.npy"] = ok[:20] + b"garbage!!" + ok[29:]
    np.save(tmp_path / "s.npy", np.array([["a", "b", "c"]]))
    cases["strings.npy"] = (tmp_path / "s.npy").read_bytes()
    cases["huge.npy"] = ok.replace(b"(10, 4)", b"(1000000000000, 4)")
    cases["wide.npy"] = ok.replace(b"(10, 4)", b"(4, 1000000)")
    cases["cut.npy"] = ok[:-8]
    cases["text.npy"] = b"1 2 3\n"
    np.save(tmp_path / "o.npy", np.array([[1, 2, 3]], dtype=object), allow_pickle=True)
    cases["object.npy"] = (tmp_path / "o.npy").read_bytes()
    np.save(tmp_path / "c.npy", np.ones((3, 3), dtype=complex))
    cases["complex.npy"] = (tmp_path / "c.npy").read_bytes()
    rec = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4", (2,))])
    np.save(tmp_path / "r.npy", rec)
    cases["subarray.npy"] = (tmp_path / "r.npy").read_bytes()
    expected = {
        "empty.npy": r"empty file, not a \.npy array",
        "zip.npy": r"a \.npz \(zip\) archive, not a \.npy array",
        "corrupt.npy": r"corrupt \.npy header \(ValueError",
        "strings.npy": r"\.npy of <U1, expected numbers",
        "huge.npy": r"\.npy points 1000000000000 exceeds the limit max_points",
        "wide.npy": r"\.npy columns 1000000 exceeds the limit max_fields",
        "cut.npy": r"\.npy data has 312 bytes, its header declares \(10, 4\)",
        "text.npy": r"not a \.npy file",
        "object.npy": r"\.npy of Python objects",
        "complex.npy": r"\.npy of complex128, expected numbers",
        "subarray.npy": r"field 'z' has shape \(2,\), expected one value",
    }
    for name, data in cases.items():
        path = _write(tmp_path, name, data)
        with pytest.raises(DataError, match=name.replace(".", r"\.") + ": " + expected[name]):
            read_cloud(path)


def test_npy_structured_sub_arrays_are_split_and_fortran_order_kept(tmp_path):
    rec = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4"), ("n", "f4", (2,))])
    rec["x"], rec["n"] = [1, 2, 3], [[1, 2], [3, 4], [5, 6]]
    np.save(tmp_path / "r.npy", rec)
    cloud = read_cloud(tmp_path / "r.npy")
    np.testing.assert_array_equal(cloud.fields["n_1"], [2, 4, 6])
    arr = np.asfortranarray(np.arange(12, dtype=float).reshape(3, 4) + 1)
    np.save(tmp_path / "f.npy", arr)
    np.testing.assert_array_equal(read_cloud(tmp_path / "f.npy").xyz, arr[:, :3])


def test_bin_size_checked_before_reading_and_zero_sweeps_refused(tmp_path):
    path = tmp_path / "sparse.bin"
    with path.open("wb") as f:
        f.truncate(1 << 30)  # 1 GB, sparse: never read
    with pytest.raises(DataError, match=r"sparse\.bin: \.bin points 67108864 exceeds the limit"):
        read_cloud(path)
    _write(tmp_path, "zero.bin", b"\0" * 16 * 100)
    with pytest.raises(DataError, match=r"zero\.bin: all 100 points are at the origin"):
        read_cloud(tmp_path / "zero.bin")
    lim.set_limits(max_file_bytes=1000)
    with pytest.raises(DataError, match=r"zero\.bin: \.bin cloud of 1600 bytes exceeds the limit"):
        read_cloud(tmp_path / "zero.bin")


def test_bin_settings_are_config_errors(tmp_path):
    path = _write(tmp_path, "c.bin", np.ones((4, 4), dtype="<f4").tobytes())
    for columns in (2, 2.5, True):
        with pytest.raises(ConfigError, match=r"c\.bin: bin_columns must be an integer >= 3"):
            read_cloud(path, bin_columns=columns)
    with pytest.raises(ConfigError, match=r"c\.bin: bin_columns 100 exceeds the limit"):
        read_cloud(path, bin_columns=100)
    with pytest.raises(ConfigError, match=r"c\.bin: bin_fields must be distinct names"):
        read_cloud(path, bin_fields=("x",))


def test_limits_raised_by_the_environment(tmp_path, monkeypatch):
    path = _write(tmp_path, "e.bin", np.ones((40, 4), dtype="<f4").tobytes())
    monkeypatch.setenv("LIDARCAM_LIMITS", "max_points=10")
    with pytest.raises(DataError, match=r"e\.bin: \.bin points 40 exceeds the limit max_points=10"):
        read_cloud(path)
    monkeypatch.setenv("LIDARCAM_LIMITS", "max_points=100")
    lim._CURRENT = None
    assert len(read_cloud(path)) == 40


def test_ring_corrections_bounded(rng):
    cloud = PointCloud(np.ones((3, 3)), {"ring": np.array([0, 1, 2], dtype=np.uint16)}, "c.pcd")
    out = correct_ring_ranges(cloud, {1: 0.5, 2_000_000_000: 1.0, -3: 1.0})  # no 15 GiB table
    assert np.linalg.norm(out.xyz[1]) == pytest.approx(np.sqrt(3) + 0.5)
    wide = PointCloud(np.ones((2, 3)), {"ring": np.array([0, 70000], dtype=np.uint32)}, "w.pcd")
    with pytest.raises(DataError, match=r"w\.pcd: ring field holds 0\.\.70000, expected"):
        correct_ring_ranges(wide, {0: 0.1})
    with pytest.raises(DataError, match=r"c\.pcd: ring 1 has a non-finite range correction"):
        correct_ring_ranges(cloud, {1: float("nan")})
