"""The resumable keyed table (experiments/sweeps/table.py) on real files: crash leftovers, durability, companions,
atomic rewrites, the results folder's config.toml, and a property test of truncation at any byte."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import NamedTuple

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiments.errors import ResultsFormatError, ResumeError
from experiments.sweeps.table import CONFIG_FILE, FieldRows, ResultsFolder, ResumableTable
from experiments.sweeps.table_io import same_nan


class Row(NamedTuple):
    k: int
    x: float
    ok: bool
    label: str

    @property
    def key(self) -> int:
        return self.k


class Part(NamedTuple):
    """A companion row: several per key of the main table."""

    k: int
    part: str

    @property
    def key(self) -> int:
        return self.k


def table(path: Path, row_type: type = Row) -> ResumableTable:
    return ResumableTable(path, FieldRows(row_type))


def rows(*keys: int) -> list[Row]:
    return [Row(k, k / 3, k % 2 == 0, f"row {k}") for k in keys]


def test_a_partial_last_line_is_dropped_and_rewrite_removes_it(tmp_path):
    path = tmp_path / "t.csv"
    t = table(path)
    for row in rows(1, 2, 3):
        t.append(row)
    t.close()
    with open(path, "a", encoding="utf-8") as f:
        f.write("4,1.33")  # a crash in the middle of a row
    t = table(path)
    assert t.recover({1, 2, 3, 4}) == rows(1, 2, 3)
    with pytest.raises(ResultsFormatError, match="ends in a partial line"):
        t.append(rows(4)[0])  # appending would glue the row to the partial line
    t.rewrite(t.recover({1, 2, 3, 4}))
    t.append(rows(4)[0])
    t.close()
    assert table(path).read() == rows(1, 2, 3, 4)
    assert path.read_text().splitlines()[0] == "k,x,ok,label"


def test_appended_rows_are_durable_and_read_back_exactly(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    values = [0.1 + 0.2, 1 / 3, 5e-324, -0.0, 1e308, math.inf, -math.inf, float("nan"), 2.0**53 + 1]
    written = [Row(i, x, i % 2 == 1, f'a, "quoted" {x}') for i, x in enumerate(values)]
    writer = table(tmp_path / "t.csv")
    for n, row in enumerate(written, 1):
        writer.append(row)
        assert len(synced) == n  # every row is fsynced as it is appended
        assert table(tmp_path / "t.csv").read() == [same_nan(r) for r in written[:n]]  # on disk before close
    writer.close()
    back = table(tmp_path / "t.csv").read()
    assert [repr(r.x) for r in back] == [repr(x) for x in values]  # -0.0 and the last bit of every float included
    assert back[7].x is math.nan  # the one NaN object: rows holding NaN compare equal
    assert back == [same_nan(r) for r in written]


def test_extended_rows_are_one_fsynced_write_read_back_as_appended_ones(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    one_by_one, together = table(tmp_path / "a.csv"), table(tmp_path / "b.csv")
    for row in rows(1, 2, 3, 4):
        one_by_one.append(row)
    together.extend(rows(1, 2))  # a new file: the header comes with the first write
    together.extend([])  # nothing: no write
    together.extend(rows(3, 4))
    assert len(synced) == 4 + 2
    one_by_one.close()
    together.close()
    assert (tmp_path / "b.csv").read_bytes() == (tmp_path / "a.csv").read_bytes()
    with pytest.raises(ResultsFormatError, match="line break"):  # a bad row: none of the batch is written
        together.extend([rows(5)[0], Row(6, 0.0, True, "two\nlines")])
    assert table(tmp_path / "b.csv").read() == rows(1, 2, 3, 4)


def test_recover_leaves_out_rows_of_keys_not_planned(tmp_path):
    t = table(tmp_path / "t.csv")
    t.rewrite(rows(1, 2, 3, 4))
    assert t.recover({2, 4, 9}) == rows(2, 4)
    assert t.recover(set()) == []
    assert table(tmp_path / "absent.csv").recover({1}) == []


def test_companion_rows_of_a_key_without_a_main_row_are_dropped(tmp_path):
    main, parts = table(tmp_path / "main.csv"), table(tmp_path / "parts.csv", Part)
    for k in (1, 2, 3):
        for p in ("a", "b"):
            parts.append(Part(k, p))  # the companion first ...
        if k < 3:
            main.append(rows(k)[0])  # ... then the row that marks the key complete; a crash before key 3's
    main.close()
    parts.close()
    found = table(tmp_path / "main.csv").recover({1, 2, 3})
    assert [r.k for r in found] == [1, 2]
    companion = table(tmp_path / "parts.csv", Part).recover({r.key for r in found})
    assert companion == [Part(1, "a"), Part(1, "b"), Part(2, "a"), Part(2, "b")]


def test_rewrite_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "t.csv"
    t = table(path)
    t.rewrite(rows(1, 2))
    before = path.read_bytes()

    def crash(src, dst):
        raise OSError("killed between writing the temporary file and renaming it")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="killed"):
        t.rewrite(rows(3, 2, 1))
    assert path.read_bytes() == before
    assert table(path).read() == rows(1, 2)
    monkeypatch.undo()
    t.rewrite(rows(3, 2, 1))
    assert table(path).read() == rows(3, 2, 1)


def test_an_empty_table_of_a_fixed_header_is_its_header(tmp_path):
    t = table(tmp_path / "t.csv")
    t.rewrite([])
    assert (tmp_path / "t.csv").read_text() == "k,x,ok,label\n"
    assert t.read() == []


def test_malformed_tables_name_the_file(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("k,y,ok,label\n")
    with pytest.raises(ResultsFormatError, match=rf"{path}: header \['k', 'y', 'ok', 'label'\] is not"):
        table(path).read()
    path.write_text("k,x,ok,label\n1,2.0,maybe,z\n")
    with pytest.raises(ResultsFormatError, match=rf"{path}: malformed row: 'maybe' is not true/false"):
        table(path).read()
    with pytest.raises(ResultsFormatError, match="holds a line break"):
        table(tmp_path / "u.csv").append(Row(1, 1.0, True, "two\nlines"))


# --- the results folder's config.toml ---------------------------------------------------------------

CONFIG = "a = 1\nb = [1.0, 2.0]\n\n[sub]\nc = \"x\"\n"


def test_a_new_folder_gets_its_config_and_resumes_with_the_same_one(tmp_path):
    out = tmp_path / "out"
    ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    assert (out / CONFIG_FILE).read_text() == CONFIG
    ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    ResultsFolder(out, "b = [1.0, 2.0]\na = 1\nsub = { c = \"x\" }\n", ["t.csv"]).prepare()  # same settings, other text
    assert (out / CONFIG_FILE).read_text() == CONFIG


def test_a_different_or_incomplete_config_is_refused_naming_the_folder(tmp_path):
    out = tmp_path / "out"
    ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    with pytest.raises(ResumeError) as info:
        ResultsFolder(out, CONFIG.replace("a = 1", "a = 2"), ["t.csv"]).prepare()
    assert str(info.value) == (f"{out} holds a t.csv of a different configuration (config.toml: requested vs existing: "
                               "a: 2 vs 1); choose another --out")
    (out / CONFIG_FILE).write_text("a = 1\n")  # truncated: b and sub.c lost
    with pytest.raises(ResumeError) as info:
        ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    assert str(info.value) == (f"cannot resume into {out}: its config.toml is incomplete, missing 2 key(s): b, sub.c; "
                               "choose another --out")
    (out / CONFIG_FILE).write_text("a = [1,\n")
    with pytest.raises(ResumeError, match=rf"cannot resume into {out}: its config.toml is not valid TOML"):
        ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    (out / CONFIG_FILE).write_bytes(b"\xff\x00garbage")
    with pytest.raises(ResumeError, match=rf"cannot resume into {out}: {out / CONFIG_FILE}: not a results file"):
        ResultsFolder(out, CONFIG, ["t.csv"]).prepare()
    assert (out / CONFIG_FILE).read_bytes() == b"\xff\x00garbage"  # left as it was


def test_a_table_without_its_config_is_refused(tmp_path):
    (tmp_path / "t.csv").write_text("k,x,ok,label\n")
    with pytest.raises(ResumeError, match=rf"{tmp_path / 't.csv'} exists without its config.toml"):
        ResultsFolder(tmp_path, CONFIG, ["t.csv"]).prepare()
    assert not (tmp_path / CONFIG_FILE).exists()


# --- a crash at any byte ------------------------------------------------------------------------------

_TEXT = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\n\r\x00"), max_size=12)
_ROWS = st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.booleans(), _TEXT), max_size=12)


@settings(max_examples=150, deadline=None)
@given(_ROWS, st.floats(0.0, 1.0))
def test_after_a_cut_at_any_byte_recover_gives_exactly_the_whole_lines(cells, where):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "t.csv"
        writer = table(path)
        written, ends = [], []
        for k, (x, ok, label) in enumerate(cells):
            written.append(same_nan(Row(k, x, ok, label)))
            writer.append(written[-1])
            ends.append(path.stat().st_size)  # where the row's line ends
        writer.close()
        cut = round(where * (ends[-1] if ends else 0))
        if ends:
            with open(path, "r+b") as f:
                f.truncate(cut)
        resumed = table(path)
        recovered = resumed.recover(set(range(len(cells))))
        assert recovered == [row for row, end in zip(written, ends) if end <= cut]
        resumed.rewrite(recovered)  # then the sweep carries on appending
        resumed.append(Row(-1, 0.5, True, "next"))
        resumed.close()
        assert table(path).read() == [*recovered, Row(-1, 0.5, True, "next")]
