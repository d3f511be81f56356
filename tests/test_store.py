"""The SQLite results store: schema, refusals, survey identity, row sync, one
transaction per record, export to CSV."""
import csv
import json
import sqlite3

import numpy as np
import pytest

from trackid import synth
from trackid.identify import fit_record
from trackid.store import (SCHEMA_VERSION, SurveyError, begin_survey, export_tables,
                           finish_survey, open_store, store_contents, store_result, sync_rows)

OPTIONS = '{"grouping": "vehicle"}'


def row(key, n, **kw):
    return {"row_key": key, "manifest_row": n, "path": f"r{n}.csv", "file_sha256": "f" * 64,
            "site": "S1", "km": 1.0, "rail": "left", "sensor": "A", "train": "RBDe560",
            "train_id": "RBDe560", "date": "2026-03-02", "channel": None,
            "speed_given_m_s": None, "direction_given": None, "notes": ""} | kw


def new_survey(conn, **kw):
    args = dict(manifest_path="/m.csv", manifest_sha256="h", label="m", options_json=OPTIONS,
                n_rows=3, toolkit_version="0.1.0") | kw
    return begin_survey(conn, **args)


@pytest.fixture(scope="module")
def fit_doc(catalogue):
    rec = synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30, L_m=0.7,
                                    z_void_m=0.5e-3, seed=2)
    return {"status": "ok", "fit": fit_record(rec, catalogue["RBDe560"]).to_dict(),
            "fit_s": 0.1}


def test_new_store_has_the_schema_in_wal_mode(tmp_path):
    conn = open_store(tmp_path / "r.sqlite")
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    assert {"surveys", "records", "axles", "groups", "findings", "store_info"} <= tables
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("SELECT value FROM store_info").fetchone()[0] == SCHEMA_VERSION
    conn.close()
    open_store(tmp_path / "r.sqlite").close()          # opens again without change


def test_refusals_name_the_file(tmp_path):
    with pytest.raises(SurveyError, match="no results store there"):
        open_store(tmp_path / "none.sqlite", create=False)
    (tmp_path / "text.sqlite").write_text("not a database at all" * 100)
    with pytest.raises(SurveyError, match=r"text.sqlite: not a SQLite database"):
        open_store(tmp_path / "text.sqlite")
    other = sqlite3.connect(tmp_path / "other.sqlite")
    other.execute("CREATE TABLE t (x)")
    other.commit()
    other.close()
    with pytest.raises(SurveyError, match=r"other.sqlite: a SQLite database with tables t; "
                                          "expected a trackid results store"):
        open_store(tmp_path / "other.sqlite")


def test_a_survey_is_its_manifest_and_options(tmp_path):
    conn = open_store(tmp_path / "r.sqlite")
    a = new_survey(conn)
    assert new_survey(conn, manifest_sha256="changed", label="March") == a
    assert conn.execute("SELECT label, manifest_sha256 FROM surveys").fetchone()[:] == (
        "March", "changed")
    assert new_survey(conn, options_json='{"grouping": "train"}') == a + 1
    assert new_survey(conn, manifest_path="/other.csv") == a + 2
    with pytest.raises(SurveyError, match="fitted by trackid 0.1.0, this is 0.2.0"):
        new_survey(conn, toolkit_version="0.2.0")
    conn.close()


def test_sync_inserts_in_manifest_order_updates_metadata_and_removes_stale_rows(tmp_path):
    conn = open_store(tmp_path / "r.sqlite")
    sid = new_survey(conn)
    pending, removed = sync_rows(conn, sid, [row("a", 2), row("b", 3), row("c", 4)])
    assert pending == {"a": 1, "b": 2, "c": 3} and removed == 0
    store_result(conn, 1, {"status": "error", "error": "bad"})
    # b's km corrected, c gone (its file changed: new key d), a unchanged
    pending, removed = sync_rows(conn, sid, [row("a", 2), row("b", 3, km=1.5), row("d", 4)])
    assert pending == {"b": 2, "d": 4} and removed == 1
    assert conn.execute("SELECT km FROM records WHERE row_key='b'").fetchone()[0] == 1.5
    pending, _ = sync_rows(conn, sid, [row("a", 2), row("b", 3), row("d", 4)],
                           retry_errors=True)
    assert pending == {"a": 1, "b": 2, "d": 4}
    assert conn.execute("SELECT error FROM records WHERE row_key='a'").fetchone()[0] is None
    conn.close()


def test_one_record_one_transaction_and_no_duplicates(tmp_path, fit_doc):
    conn = open_store(tmp_path / "r.sqlite")
    sid = new_survey(conn)
    sync_rows(conn, sid, [row("a", 2), row("b", 3)])
    assert store_result(conn, 1, fit_doc)
    assert not store_result(conn, 1, fit_doc)           # already stored: nothing written
    count = lambda t: conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0]  # noqa: E731
    assert (count("axles"), count("groups")) == (12, 3)
    r = conn.execute("SELECT * FROM records WHERE record_id=1").fetchone()
    s = fit_doc["fit"]["summary"]
    assert (r["status"], r["stiffness_kN_per_mm"], r["z_void_mm"], r["n_axles"]) == (
        "ok", s["stiffness_kN_per_mm"], s["z_void_mm"], 12)
    # a result that fails half-way leaves the row pending and writes nothing
    broken = {"status": "ok", "fit": {**fit_doc["fit"], "groups": [{"axles": [0]}]}}
    with pytest.raises(KeyError):
        store_result(conn, 2, broken)
    assert conn.execute("SELECT status FROM records WHERE record_id=2").fetchone()[0] == "pending"
    assert (count("axles"), count("groups")) == (12, 3)
    finish_survey(conn, sid)
    assert conn.execute("SELECT finished_utc FROM surveys").fetchone()[0] is None
    store_result(conn, 2, {"status": "error", "error": "x"})
    finish_survey(conn, sid)
    assert conn.execute("SELECT finished_utc FROM surveys").fetchone()[0]
    # removing a row removes its axles and groups
    sync_rows(conn, sid, [row("b", 3)])
    assert (count("axles"), count("groups")) == (0, 0)
    conn.close()


def test_export_writes_every_table_as_csv(tmp_path, fit_doc):
    db = tmp_path / "r.sqlite"
    conn = open_store(db)
    sid = new_survey(conn)
    sync_rows(conn, sid, [row("a", 2), row("b", 3)])
    store_result(conn, 1, fit_doc)
    store_result(conn, 2, {"status": "error", "error": "line 7: found 'x', expected a number"})
    conn.close()
    paths = export_tables(db, tmp_path / "out")
    assert [p.name for p in paths] == ["surveys.csv", "records.csv", "axles.csv", "groups.csv",
                                       "findings.csv"]
    contents = store_contents(db, results_only=False)
    for p in paths:
        with open(p, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        columns, stored = contents[p.stem]
        assert rows[0] == columns and len(rows) - 1 == len(stored)
    records = list(csv.DictReader(open(tmp_path / "out" / "records.csv", encoding="utf-8")))
    assert records[1]["error"] == "line 7: found 'x', expected a number"
    assert records[1]["stiffness_kN_per_mm"] == ""                  # NULL
    assert float(records[0]["stiffness_kN_per_mm"]) == fit_doc["fit"]["summary"][
        "stiffness_kN_per_mm"]                                      # full precision


def test_columns_added_later_appear_in_stores_written_before(tmp_path, fit_doc):
    db = tmp_path / "r.sqlite"
    conn = open_store(db)
    sync_rows(conn, new_survey(conn), [row("a", 2)])
    store_result(conn, 1, fit_doc)
    stored = [r[0] for r in conn.execute("SELECT missing_fraction FROM axles ORDER BY axle")]
    assert stored == [a["missing_fraction"] for a in sorted(fit_doc["fit"]["axles"],
                                                            key=lambda a: a["index"])]
    # a store written before the columns existed gains them, empty, and keeps its rows
    conn.execute("ALTER TABLE axles DROP COLUMN missing_fraction")
    conn.execute("ALTER TABLE records DROP COLUMN direction_given")
    conn.close()
    conn = open_store(db)
    rows = conn.execute("SELECT wheel_load_kN, missing_fraction FROM axles").fetchall()
    assert len(rows) == 12 and all(r[1] is None and r[0] is not None for r in rows)
    rows = conn.execute("SELECT L_m, direction_given FROM records").fetchall()
    assert len(rows) == 1 and rows[0][0] is not None and rows[0][1] is None
    conn.close()


def test_json_columns_carry_null_for_what_is_not_a_number(tmp_path, fit_doc):
    # a document with NaN or inf anywhere is stored as standard JSON, the rest unchanged
    conn = open_store(tmp_path / "r.sqlite")
    sync_rows(conn, new_survey(conn), [row("a", 2)])
    fit = dict(fit_doc["fit"], extra={"nan": float("nan"), "values": [1.5, np.inf, np.float64(-np.inf)]})
    store_result(conn, 1, dict(fit_doc, fit=fit))
    text = conn.execute("SELECT fit_json FROM records").fetchone()[0]
    conn.close()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text)["extra"] == {"nan": None, "values": [1.5, None, None]}
    assert json.loads(text)["axles"] == json.loads(json.dumps(fit_doc["fit"]["axles"]))
