"""The one CSV table reader: the picked columns, and every bad file refused naming its row."""

from __future__ import annotations

import numpy as np
import pytest

from nftsmc_pin.csv_tables import read_csv_columns
from nftsmc_pin.exceptions import InvalidInputError


def _pick_t_and_b(header):
    return [header.index("t"), header.index("b")]


def test_the_picked_columns_in_the_order_picked(tmp_path):
    path = tmp_path / "table.csv"
    path.write_bytes("\ufeff t , a, b\n0,1,2\n0.5,3,4\n\n\n".encode())  # BOM, spaces, blank end
    header, values = read_csv_columns(path, "log", _pick_t_and_b, 1 << 20)
    assert header == ["t", "a", "b"]
    np.testing.assert_array_equal(values, [[0.0, 2.0], [0.5, 4.0]])
    _, reversed_ = read_csv_columns(path, "log", lambda h: [2, 0], 1 << 20)
    np.testing.assert_array_equal(reversed_, [[2.0, 0.0], [4.0, 0.5]])


@pytest.mark.parametrize("content, words", [
    ("", "is empty: it needs a header row"),
    ("t,a,b\n", "has no rows of data"),
    ("t,a,t\n0,1,2\n", "names column 't' twice \\(again as column 3\\)"),
    ("t,a,b\n0,1,2\n\n1,2,3\n", "row 3 is empty \\(a row lost\\?\\)"),
    ("t,a,b\n0,1,2\n1,2\n", "row 3 has 2 cells; the header has 3"),
    ("t,a,b\n0,1,2\n1,2,3,4\n", "row 3 has 4 cells; the header has 3"),
    ("t,a,b\n0,1,2\n1,2,x\n", "row 3, column 'b': 'x' is not a number"),
])
def test_a_bad_table_is_refused_naming_its_row(tmp_path, content, words):
    path = tmp_path / "table.csv"
    path.write_text(content)
    with pytest.raises(InvalidInputError, match=words):
        read_csv_columns(path, "log", _pick_t_and_b, 1 << 20)


def test_an_unpicked_cell_may_be_anything(tmp_path):
    path = tmp_path / "table.csv"
    path.write_text("t,a,b\n0,text,2\n")
    assert read_csv_columns(path, "log", _pick_t_and_b, 1 << 20)[1].tolist() == [[0.0, 2.0]]


def test_files_that_are_not_tables_are_refused_unread(tmp_path):
    big = tmp_path / "big.csv"
    big.write_text("t,a,b\n" + "0,1,2\n" * 100)
    with pytest.raises(InvalidInputError, match=r"log .* more than the 64 bytes a CSV file may"):
        read_csv_columns(big, "log", _pick_t_and_b, 64)
    latin = tmp_path / "latin.csv"
    latin.write_bytes("t,a,b\n0,1,2\n1,\xe9,2\n".encode("latin-1"))
    with pytest.raises(InvalidInputError, match="not a text \\(UTF-8\\) CSV file"):
        read_csv_columns(latin, "log", _pick_t_and_b, 1 << 20)
    with pytest.raises(InvalidInputError, match="log file not found"):
        read_csv_columns(tmp_path / "missing.csv", "log", _pick_t_and_b, 1 << 20)
    with pytest.raises(InvalidInputError, match="is a folder"):
        read_csv_columns(tmp_path, "log", _pick_t_and_b, 1 << 20)
