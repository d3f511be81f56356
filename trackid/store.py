"""The results store of site surveys: one SQLite file, tables as CSV on export.

Tables (schema ``trackid.store/1``, all values in the units their column names
carry):

``surveys``
    One row per survey: the manifest (absolute path and SHA-256), the fit
    options as JSON, the toolkit version, when it was started and finished
    (``finished_utc`` is empty while it runs or after it was killed).
``records``
    One row per manifest row: where and when it was measured, the speed and
    direction the manifest gives (``speed_given_m_s``, ``direction_given``;
    empty where the passage finds them; ``direction_given`` empty too in stores
    written before the column was added), ``status``
    (``pending`` until fitted, then ``ok`` or ``error`` with the ``error``
    text), the passage (speed, direction), the whole-passage fit (L,
    stiffness, void depth with standard errors), warnings, the diagnosis
    verdict and the full ``trackid.fit/1`` document.
``axles``
    Wheel load of every axle of every fitted record, and the fraction of
    the samples near it that were missing (a gap the fit worked around;
    empty in stores written before the column was added).
``groups``
    L, stiffness and void depth per axle group (vehicle) of every record.
``findings``
    Diagnosis findings per record, when diagnosed: cause, parameters and the
    measured gain (RMS before and after, delta BIC, held-out RMS), and the
    finding as JSON.

Each record is written in one transaction when it finishes, in WAL mode, so
that a survey that is killed loses nothing that finished and a report can
read the store while a survey writes it. Rows are keyed by the survey and the
row's identity (:func:`trackid.survey.row_key`), so resuming neither redoes nor
duplicates them.
"""
from contextlib import contextmanager
import csv
import datetime as dt
import json
from pathlib import Path
import sqlite3

import numpy as np

from .record import RecordError, finite_or_none, json_ready

__all__ = ["SurveyError", "SCHEMA_VERSION", "TABLES", "open_store", "transaction",
           "begin_survey", "sync_rows", "store_result", "finish_survey", "export_tables",
           "table_rows", "store_contents", "RUN_COLUMNS"]

SCHEMA_VERSION = "trackid.store/1"

#: Tables in the order they are exported, with the columns that order their rows.
TABLES = {"surveys": "survey_id", "records": "record_id", "axles": "record_id, axle",
          "groups": "record_id, grp", "findings": "record_id, finding"}

class SurveyError(RecordError):
    """A survey manifest, results store or survey option that cannot be used.

    The message names the file, the row or table and what was expected. It is
    a :class:`~trackid.record.RecordError` so that the command line reports it
    as it reports every other refusal.
    """


_SCHEMA = """
CREATE TABLE store_info (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE surveys (
    survey_id INTEGER PRIMARY KEY AUTOINCREMENT,
    label TEXT NOT NULL,
    manifest_path TEXT NOT NULL,
    manifest_sha256 TEXT NOT NULL,
    options_json TEXT NOT NULL,
    toolkit_version TEXT NOT NULL,
    n_rows INTEGER NOT NULL,
    started_utc TEXT NOT NULL,
    finished_utc TEXT,
    UNIQUE (manifest_path, options_json)
);
CREATE TABLE records (
    record_id INTEGER PRIMARY KEY AUTOINCREMENT,
    survey_id INTEGER NOT NULL REFERENCES surveys (survey_id) ON DELETE CASCADE,
    row_key TEXT NOT NULL,
    manifest_row INTEGER NOT NULL,
    path TEXT NOT NULL,
    file_sha256 TEXT,
    site TEXT NOT NULL,
    km REAL NOT NULL,
    rail TEXT NOT NULL,
    sensor TEXT NOT NULL,
    train TEXT NOT NULL,
    train_id TEXT,
    date TEXT NOT NULL,
    channel TEXT,
    speed_given_m_s REAL,
    direction_given TEXT,
    notes TEXT,
    status TEXT NOT NULL CHECK (status IN ('pending', 'ok', 'error')),
    error TEXT,
    channel_fitted TEXT,
    speed_m_s REAL,
    acceleration_m_s2 REAL,
    direction TEXT,
    n_axles INTEGER,
    L_m REAL,
    L_se_m REAL,
    stiffness_kN_per_mm REAL,
    stiffness_se_kN_per_mm REAL,
    foundation_modulus_MN_per_m2 REAL,
    support_stiffness_kN_per_mm REAL,
    z_void_mm REAL,
    z_void_se_mm REAL,
    rms_residual_mm REAL,
    converged INTEGER,
    n_warnings INTEGER,
    warnings_json TEXT,
    verdict TEXT,
    fit_json TEXT,
    diagnosis_json TEXT,
    fit_s REAL,
    finished_utc TEXT,
    UNIQUE (survey_id, row_key)
);
CREATE INDEX records_by_site ON records (survey_id, site, rail, sensor);
CREATE TABLE axles (
    record_id INTEGER NOT NULL REFERENCES records (record_id) ON DELETE CASCADE,
    axle INTEGER NOT NULL,
    vehicle INTEGER NOT NULL,
    time_s REAL,
    wheel_load_kN REAL,
    wheel_load_se_kN REAL,
    axle_load_if_symmetric_kN REAL,
    peak_found INTEGER,
    missing_fraction REAL,
    PRIMARY KEY (record_id, axle)
);
CREATE TABLE groups (
    record_id INTEGER NOT NULL REFERENCES records (record_id) ON DELETE CASCADE,
    grp INTEGER NOT NULL,
    first_axle INTEGER,
    last_axle INTEGER,
    n_axles INTEGER,
    L_m REAL,
    L_se_m REAL,
    stiffness_kN_per_mm REAL,
    stiffness_se_kN_per_mm REAL,
    foundation_modulus_MN_per_m2 REAL,
    support_stiffness_kN_per_mm REAL,
    z_void_mm REAL,
    z_void_se_mm REAL,
    rms_residual_mm REAL,
    n_samples INTEGER,
    PRIMARY KEY (record_id, grp)
);
CREATE TABLE findings (
    record_id INTEGER NOT NULL REFERENCES records (record_id) ON DELETE CASCADE,
    finding INTEGER NOT NULL,
    cause TEXT NOT NULL,
    parameters_json TEXT,
    rms_before_mm REAL,
    rms_after_mm REAL,
    delta_bic REAL,
    holdout_rms_before_mm REAL,
    holdout_rms_after_mm REAL,
    finding_json TEXT,
    PRIMARY KEY (record_id, finding)
);
"""

#: Manifest columns of a records row, set when the row is first stored.
_ROW_COLUMNS = ("row_key", "manifest_row", "path", "file_sha256", "site", "km", "rail",
                "sensor", "train", "train_id", "date", "channel", "speed_given_m_s",
                "direction_given", "notes")
#: Columns added to the schema after stores were written: (table, column, type).
_ADDED_COLUMNS = (("axles", "missing_fraction", "REAL"), ("records", "direction_given", "TEXT"))
#: What may change in the manifest without the row being fitted again.
_METADATA_COLUMNS = ("manifest_row", "site", "km", "rail", "sensor", "date", "notes")
_GROUP_KEYS = ("L_m", "L_se_m", "stiffness_kN_per_mm", "stiffness_se_kN_per_mm",
               "foundation_modulus_MN_per_m2", "support_stiffness_kN_per_mm", "z_void_mm",
               "z_void_se_mm", "rms_residual_mm")
_FINDING_KEYS = ("rms_before_mm", "rms_after_mm", "delta_bic", "holdout_rms_before_mm",
                 "holdout_rms_after_mm")


def _now_utc():
    return dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")


def _json(value):
    return json.dumps(json_ready(value), default=_json_scalar, sort_keys=True, allow_nan=False)


def _json_scalar(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


@contextmanager
def transaction(conn):
    """One write transaction: committed on success, rolled back on any error."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    except BaseException:
        conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")


def open_store(path, *, create=True):
    """Open (and with ``create`` make) a results store.

    Parameters
    ----------
    path : str or path-like
    create : bool
        Create the file and its tables when absent; otherwise refuse.

    Returns
    -------
    sqlite3.Connection
        In autocommit mode (writes go through :func:`transaction`), WAL
        journal, foreign keys enforced, rows as :class:`sqlite3.Row`.

    Raises
    ------
    SurveyError
        When the file is absent (and not ``create``), is not SQLite, or is not a
        trackid store of this schema version.
    """
    path = Path(path)
    if not create and not path.is_file():
        raise SurveyError(f"{path}: no results store there; expected the --db file that "
                          "'trackid survey' wrote")
    try:
        conn = sqlite3.connect(path, isolation_level=None, timeout=30.0)
        conn.row_factory = sqlite3.Row
        conn.execute("PRAGMA journal_mode=WAL")
        # in WAL mode a commit survives the process being killed; NORMAL only
        # leaves the last commits to a power cut, and saves an fsync per record
        conn.execute("PRAGMA synchronous=NORMAL")
        conn.execute("PRAGMA foreign_keys=ON")
        names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    except sqlite3.DatabaseError as exc:
        raise SurveyError(f"{path}: not a SQLite database ({exc}); expected a trackid results "
                          "store") from None
    if not names:
        with transaction(conn):
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    conn.execute(statement)
            conn.execute("INSERT INTO store_info VALUES ('schema', ?)", (SCHEMA_VERSION,))
        return conn
    version = None
    if "store_info" in names:
        row = conn.execute("SELECT value FROM store_info WHERE key='schema'").fetchone()
        version = row[0] if row else None
    if version != SCHEMA_VERSION:
        conn.close()
        found = (f"a results store of schema {version}" if version else
                 f"a SQLite database with tables {', '.join(sorted(names))}")
        raise SurveyError(f"{path}: {found}; expected a trackid results store of schema "
                          f"{SCHEMA_VERSION}")
    # a store written before a column was added gains it, empty for the rows
    # already there (nothing else changes)
    for table, column, kind in _ADDED_COLUMNS:
        if column not in {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}:
            conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
    return conn


def begin_survey(conn, *, manifest_path, manifest_sha256, label, options_json, n_rows,
                 toolkit_version):
    """The id of the survey of this manifest and these options, created or resumed.

    Raises
    ------
    SurveyError
        When the survey was started by another toolkit version: its results
        must not be mixed with this version's.
    """
    with transaction(conn):
        row = conn.execute("SELECT survey_id, toolkit_version FROM surveys WHERE "
                           "manifest_path=? AND options_json=?",
                           (manifest_path, options_json)).fetchone()
        if row is None:
            cur = conn.execute(
                "INSERT INTO surveys (label, manifest_path, manifest_sha256, options_json, "
                "toolkit_version, n_rows, started_utc) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (label, manifest_path, manifest_sha256, options_json, toolkit_version, n_rows,
                 _now_utc()))
            return cur.lastrowid
        if row["toolkit_version"] != toolkit_version:
            raise SurveyError(
                f"survey {row['survey_id']} of {manifest_path} (same options) was fitted by "
                f"trackid {row['toolkit_version']}, this is {toolkit_version}; expected the same "
                "version to resume it: finish it with that version, or write to another --db")
        conn.execute("UPDATE surveys SET label=?, manifest_sha256=?, n_rows=?, finished_utc=NULL "
                     "WHERE survey_id=?", (label, manifest_sha256, n_rows, row["survey_id"]))
        return row["survey_id"]


def sync_rows(conn, survey_id, rows, *, retry_errors=False):
    """Make the survey's stored rows those of the manifest; return what is left to fit.

    Rows new to the store are inserted as ``pending`` in manifest order; rows
    already stored keep their results (their site, km, rail, sensor, date,
    notes and manifest line are updated); stored rows that the manifest no
    longer lists (their file, channel, train or speed changed) are removed.

    Parameters
    ----------
    conn : sqlite3.Connection
    survey_id : int
    rows : list of dict
        Per manifest row, the values of the manifest columns of ``records``.
    retry_errors : bool
        Set rows stored with an error back to ``pending``.

    Returns
    -------
    pending : dict
        record_id by row_key of the rows to fit.
    n_removed : int
    """
    with transaction(conn):
        stored = {r["row_key"]: (r["record_id"], r["status"]) for r in conn.execute(
            "SELECT row_key, record_id, status FROM records WHERE survey_id=?", (survey_id,))}
        wanted = {r["row_key"] for r in rows}
        stale = [stored[k][0] for k in stored if k not in wanted]
        conn.executemany("DELETE FROM records WHERE record_id=?", [(i,) for i in stale])
        insert = (f"INSERT INTO records (survey_id, status, {', '.join(_ROW_COLUMNS)}) VALUES "
                  f"(?, 'pending', {', '.join('?' * len(_ROW_COLUMNS))})")
        update = (f"UPDATE records SET {', '.join(f'{c}=?' for c in _METADATA_COLUMNS)} "
                  "WHERE record_id=?")
        for r in rows:
            if r["row_key"] in stored:
                conn.execute(update, [r[c] for c in _METADATA_COLUMNS]
                             + [stored[r["row_key"]][0]])
            else:
                conn.execute(insert, [survey_id] + [r[c] for c in _ROW_COLUMNS])
        if retry_errors:
            conn.execute("UPDATE records SET status='pending', error=NULL, fit_s=NULL, "
                         "finished_utc=NULL WHERE survey_id=? AND status='error'", (survey_id,))
        pending = {r["row_key"]: r["record_id"] for r in conn.execute(
            "SELECT row_key, record_id FROM records WHERE survey_id=? AND status='pending'",
            (survey_id,))}
    return pending, len(stale)


def store_result(conn, record_id, result):
    """Write one finished record (fit or error) in one transaction.

    Parameters
    ----------
    conn : sqlite3.Connection
    record_id : int
    result : dict
        As :func:`trackid.survey.fit_task` returns it.

    Returns
    -------
    bool
        False when the row was no longer pending (stored by another run), and
        nothing was written.
    """
    finished = _now_utc()
    with transaction(conn):
        if result["status"] == "error":
            cur = conn.execute("UPDATE records SET status='error', error=?, fit_s=?, "
                               "finished_utc=? WHERE record_id=? AND status='pending'",
                               (result["error"], finite_or_none(result.get("fit_s")), finished,
                                record_id))
            return cur.rowcount == 1
        fit = result["fit"]
        s = fit["summary"]
        cur = conn.execute(
            "UPDATE records SET status='ok', error=NULL, channel_fitted=?, speed_m_s=?, "
            "acceleration_m_s2=?, direction=?, n_axles=?, "
            + ", ".join(f"{k}=?" for k in _GROUP_KEYS)
            + ", converged=?, n_warnings=?, warnings_json=?, verdict=?, fit_json=?, "
            "diagnosis_json=?, fit_s=?, finished_utc=? WHERE record_id=? AND status='pending'",
            [fit["channel"], finite_or_none(fit["speed_m_s"]), finite_or_none(fit["acceleration_m_s2"]),
             fit["direction"], len(fit["axles"])] + [finite_or_none(s[k]) for k in _GROUP_KEYS]
            + [int(bool(fit["solver"]["converged"])), len(fit["warnings"]),
               _json(fit["warnings"]), result.get("verdict"), _json(fit),
               _json(result["diagnosis"]) if result.get("diagnosis") else None,
               finite_or_none(result.get("fit_s")), finished, record_id])
        if cur.rowcount != 1:
            return False
        conn.executemany(
            "INSERT INTO axles VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            [(record_id, a["index"], a["vehicle"], finite_or_none(a["time_s"]),
              finite_or_none(a["wheel_load_kN"]), finite_or_none(a["wheel_load_se_kN"]),
              finite_or_none(a["axle_load_if_symmetric_kN"]), int(bool(a["peak_found"])),
              finite_or_none(a.get("missing_fraction")))
             for a in fit["axles"]])
        conn.executemany(
            f"INSERT INTO groups VALUES ({', '.join('?' * (6 + len(_GROUP_KEYS)))})",
            [(record_id, i, min(g["axles"]), max(g["axles"]), len(g["axles"]))
             + tuple(finite_or_none(g[k]) for k in _GROUP_KEYS) + (g["n_samples"],)
             for i, g in enumerate(fit["groups"])])
        findings = (result.get("diagnosis") or {}).get("findings", [])
        conn.executemany(
            f"INSERT INTO findings VALUES ({', '.join('?' * (5 + len(_FINDING_KEYS)))})",
            [(record_id, i, str(f.get("cause", "")), _json(f.get("parameters", {})))
             + tuple(finite_or_none(f.get(k)) for k in _FINDING_KEYS) + (_json(f),)
             for i, f in enumerate(findings)])
    return True


def finish_survey(conn, survey_id):
    """Mark the survey finished when no row is pending any more."""
    with transaction(conn):
        conn.execute("UPDATE surveys SET finished_utc=? WHERE survey_id=? AND NOT EXISTS "
                     "(SELECT 1 FROM records WHERE survey_id=? AND status='pending')",
                     (_now_utc(), survey_id, survey_id))


def table_rows(conn, table):
    """Column names and rows of a store table, in a stable order."""
    cur = conn.execute(f"SELECT * FROM {table} ORDER BY {TABLES[table]}")
    return [d[0] for d in cur.description], [tuple(r) for r in cur]


#: Columns that say when and how fast a run went, not what it found.
RUN_COLUMNS = {"surveys": ("started_utc", "finished_utc"), "records": ("fit_s", "finished_utc")}


def store_contents(db, *, results_only=True):
    """Every table of a store as (columns, rows), e.g. to compare two stores.

    Parameters
    ----------
    db : str or path-like
    results_only : bool
        Leave out the :data:`RUN_COLUMNS` (timestamps and fit times), so that
        two runs of the same survey compare equal.

    Returns
    -------
    dict of str to (list of str, list of tuple)
    """
    conn = open_store(db, create=False)
    try:
        out = {}
        for table in TABLES:
            columns, rows = table_rows(conn, table)
            keep = [i for i, c in enumerate(columns)
                    if not (results_only and c in RUN_COLUMNS.get(table, ()))]
            out[table] = ([columns[i] for i in keep], [tuple(r[i] for i in keep) for r in rows])
    finally:
        conn.close()
    return out


def export_tables(db, out_dir):
    """Write every table of a store as ``<table>.csv`` in ``out_dir``.

    Empty cells are SQL NULL; floats are written as Python prints them (exactly); JSON
    columns (``*_json``) hold JSON text.

    Parameters
    ----------
    db : str or path-like
    out_dir : str or path-like
        Created if absent.

    Returns
    -------
    list of pathlib.Path
    """
    out_dir = Path(out_dir)
    conn = open_store(db, create=False)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for table in TABLES:
            columns, rows = table_rows(conn, table)
            path = out_dir / f"{table}.csv"
            with open(path, "w", newline="", encoding="utf-8") as fh:
                writer = csv.writer(fh)
                writer.writerow(columns)
                writer.writerows(["" if v is None else v for v in row] for row in rows)
            written.append(path)
    finally:
        conn.close()
    return written
