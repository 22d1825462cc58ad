"""Fuzz suite of the cone-table reader (issue 14, section 5): wide, pairs and long tables.

Deterministic mutations (:mod:`text_mutations`) and seeded, bounded hypothesis runs of
random operations and random cells; the contract: a one-line LidarcamError naming the
file, or records that pass the reader's invariants (every record has a finite truth and a
finite measurement, distances >= 0, printable cone and sensor names); never another
exception.
"""

from __future__ import annotations

import unicodedata
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from text_mutations import apply_ops, check_reader, mutations, operations

from lidarcam.datasets.cones import (
    long_csv_text,
    measured_distance_m,
    read_cone_table,
    true_distance_m,
)

FUZZ = settings(
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
WIDE = (
    "Cones\tTrue x\tTrue y\tTrue Distance\tCam x\tCam y\tCam Distance\tCam Error\t"
    "Lidar x\tLidar y\tLidar Distance\tLidar Error\n"
    "Blue 1\t3.0\t4.0\t5.00\t3.3\t4.4\t5.50\t0.50\t3.0\t4.1\t5.08\t0.08\n"
    "Blue 2\t6.0\t8.0\t10.00\t6.6\t8.9\t11.08\t1.08\t6.0\t8.0\t10.00\t0.00\n"
    "Yellow 1\t2.0\t0.0\t2.00\t1.9\t0.1\t1.90\t0.10\t\t\t\t\n"
)
PAIRS = (
    "True Distance\tError (Calculated - True)\tTrue Distance\tError (Calculated - True)\n"
    "2\t0.24\t6\t1.5\n3\t0.3\t\nCode link:\nhttps://example.org/x\n"
)
SEMICOLON = "Cone;True Distance;Zed Distance\nc1;2,5;2,61\nc2;4,0;4,2\n"
LONG = (
    "cone,sensor,true_x,true_y,true_distance,x,y,distance,table_error\n"
    "Blue 1,Cam,3,4,5,3.3,4.4,5.5,0.5\nBlue 1,Lidar,3,4,5,3,4.1,5.08,0.08\n"
    "Yellow 1,Cam,2,0,2,1.9,0.1,1.9,0.1\n"
)
TABLES = {"wide.tsv": WIDE, "pairs.tsv": PAIRS, "semicolon.csv": SEMICOLON, "long.csv": LONG}
INVISIBLE = ("Cc", "Cf", "Zl", "Zp")


def table_ok(table) -> None:
    r = table.records
    assert len(r) > 0
    truth, measured = true_distance_m(r), measured_distance_m(r)
    assert np.isfinite(truth).all() and np.isfinite(measured).all()
    assert (r.true_distance_m[np.isfinite(r.true_distance_m)] >= 0).all()
    assert (r.distance_m[np.isfinite(r.distance_m)] >= 0).all()
    for name in [*r.cone, *r.sensor]:
        assert name and not any(unicodedata.category(c) in INVISIBLE for c in name), repr(name)
    long_csv_text(r)  # the records can be written back


@pytest.mark.parametrize("name", list(TABLES))
def test_valid_and_crlf_tables_read_the_same(tmp_path, name):
    path = tmp_path / name
    check_reader(read_cone_table, path, TABLES[name].encode(), table_ok, "valid")
    first = long_csv_text(read_cone_table(path).records)
    check_reader(read_cone_table, path, TABLES[name].replace("\n", "\r\n").encode(), table_ok, "")
    assert long_csv_text(read_cone_table(path).records) == first


@pytest.mark.parametrize("name", list(TABLES))
def test_mutations(tmp_path, name):
    counts = Counter()
    for what, data in mutations(TABLES[name], max_numbers=30):
        check_reader(read_cone_table, tmp_path / name, data, table_ok, what, counts)
    assert counts["error"] > 0  # the mutations do reach the validation
    print(f"{name}: {sum(counts.values())} mutation cases, {dict(counts)}")  # pytest -s


@pytest.mark.parametrize("name", list(TABLES))
@FUZZ
@given(ops=operations())
def test_random_operations(tmp_path, name, ops):
    check_reader(read_cone_table, tmp_path / name, apply_ops(TABLES[name], ops), table_ok, str(ops))


@FUZZ
@given(
    header=st.lists(st.text(max_size=12), min_size=1, max_size=6),
    rows=st.lists(st.lists(st.text(max_size=6) | st.floats().map(repr), max_size=6), max_size=4),
    sep=st.sampled_from(["\t", ",", ";"]),
)
def test_random_cells(tmp_path, header, rows, sep):
    text = "\n".join(sep.join(cells) for cells in [header, *rows]) + "\n"
    check_reader(read_cone_table, tmp_path / "random.tsv", text.encode(), table_ok, repr(text))
