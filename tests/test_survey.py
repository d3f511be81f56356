"""Survey manifests (CSV and TOML, and their refusals) and the batch: bad records,
re-runs that redo nothing, edits that redo only what changed, the command line."""
from dataclasses import replace
import hashlib
import io
import json
import shutil
import sqlite3
import sys
import types

import numpy as np
import pytest

from trackid import survey
from trackid.cli import main as cli_main
from trackid.io import write_record
from trackid.store import open_store, store_result
from trackid.survey import FitOptions, FitTask, SurveyError, read_manifest, run_survey
from trackid.survey_synth import line_locations, write_survey

HEADER = "path,site,km,rail,sensor,train,date"


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


# --- manifest --------------------------------------------------------------------------

def test_csv_manifest_rows_and_conventions(tmp_path):
    m = write(tmp_path / "m.csv", "# March survey, line 250\n" + HEADER + ",channel,notes\n"
              "a.csv,S1,12.345,left,A,RBDe560,2026-03-02,,\n"
              "\n"
              "b.csv, S2 ,12+500,right,void,trains/x.toml,2026-03-02T14:05,void,after tamping\n")
    man = read_manifest(m)
    assert man.label == "m" and len(man.sha256) == 64
    a, b = man.rows
    assert (a.row, a.place, a.km, a.channel) == (3, "line 3", 12.345, None)
    assert (b.row, b.site, b.km, b.date, b.channel, b.notes) == (
        5, "S2", 12.5, "2026-03-02T14:05:00", "void", "after tamping")
    assert man.record_path(b) == (tmp_path / "b.csv").resolve()


def test_german_locale_csv_with_semicolons_and_decimal_commas(tmp_path):
    m = write(tmp_path / "m.csv", HEADER.replace(",", ";") + ";speed_m_s\n"
              "a.csv;S1;12,345;left;A;RBDe560;2026-03-02;33,5\n")
    row = read_manifest(m).rows[0]
    assert row.km == 12.345 and row.speed_m_s == 33.5


def test_toml_manifest_with_defaults_equals_the_csv(tmp_path):
    csv_m = write(tmp_path / "m.csv", HEADER + "\na.csv,S1,12.345,left,A,RBDe560,2026-03-02\n"
                  "b.csv,S2,12.5,left,A,RBDe560,2026-03-02\n")
    toml_m = write(tmp_path / "m.toml", 'label = "March 2026"\n'
                   '[defaults]\nrail = "left"\nsensor = "A"\ntrain = "RBDe560"\n'
                   "date = 2026-03-02\n"
                   '[[records]]\npath = "a.csv"\nsite = "S1"\nkm = 12.345\n'
                   '[[records]]\npath = "b.csv"\nsite = "S2"\nkm = "12+500"\n')
    a, b = read_manifest(csv_m), read_manifest(toml_m)
    assert b.label == "March 2026"
    strip = lambda rows: [(r.path, r.site, r.km, r.rail, r.sensor, r.train, r.date)  # noqa: E731
                          for r in rows]
    assert strip(a.rows) == strip(b.rows)
    assert b.rows[1].place == "[[records]] entry 2"


def test_the_direction_column_and_the_row_key(tmp_path):
    m = write(tmp_path / "m.csv", HEADER + ",direction\n"
              "a.csv,S1,1.0,left,A,RBDe560,2026-03-02,Reverse\n"
              "b.csv,S1,1.2,left,B,RBDe560,2026-03-02,\n")
    a, b = read_manifest(m).rows
    assert (a.direction, b.direction) == ("reverse", None)
    keys = {d: survey.row_key(replace(b, direction=d), "f" * 64, "t" * 64)
            for d in (None, "forward", "reverse")}
    assert len(set(keys.values())) == 3
    # a row without a direction keeps the key of stores written before the column
    ident = ["b.csv", None, "RBDe560", None, "f" * 64, "t" * 64]
    assert keys[None] == hashlib.sha256(json.dumps(ident).encode()).hexdigest()


@pytest.mark.parametrize("body, words", [
    ("path,site,km,rail,train,date\na.csv,S1,1.0,left,RBDe560,2026-03-02\n",
     ["line 1", "no column(s) 'sensor'"]),
    (HEADER + ",kilometre\na.csv,S1,1.0,left,A,RBDe560,2026-03-02,1\n",
     ["line 1", "unknown column(s) 'kilometre'"]),
    (HEADER + "\na.csv,S1,12.3x,left,A,RBDe560,2026-03-02\n",
     ["line 2", "km is '12.3x'", "expected a kilometre position"]),
    (HEADER + "\na.csv,S1,12.3,left,A,RBDe560,02.03.2026\n",
     ["line 2", "date is '02.03.2026'", "expected an ISO 8601 date"]),
    (HEADER + "\na.csv,S1,1.0,left,A,RBDe560,2026-03-02\nb.csv,S1,1.0,left,A,RBDe560,2026-03-02\n"
     "./a.csv,S1,1.0,left,A,ICE1,2026-03-05\n",
     ["line 4 lists ./a.csv again (first on line 2)", "expected each record once"]),
    (HEADER + "\na.csv,S1,1.0,left,A,,2026-03-02\n",
     ["line 2", "column 'train' is empty", "catalogue id"]),
    (HEADER + "\na.csv,S1,1.0,left,A,RBDe560\n", ["line 2", "6 fields; expected 7"]),
    (HEADER + "\na.csv,S1,1.0,left,A,RBDe560,2026-03-02\nb.csv,S1,1.2,left,A,RBDe560,2026-03-02\n",
     ["line 3 puts site S1, rail left, sensor A at km 1.200", "line 2 at km 1.000"]),
    (HEADER + ",speed_m_s\na.csv,S1,1.0,left,A,RBDe560,2026-03-02,-3\n",
     ["line 2", "speed_m_s is '-3'", "positive speed"]),
    (HEADER + ",direction\na.csv,S1,1.0,left,A,RBDe560,2026-03-02,backwards\n",
     ["line 2", "direction is 'backwards'", "expected forward", "reverse"]),
    ("# only a comment\n", ["the manifest is empty"]),
    (HEADER + "\n", ["lists no records"]),
])
def test_bad_csv_manifest_is_refused_naming_file_row_and_expectation(tmp_path, body, words):
    m = write(tmp_path / "survey.csv", body)
    with pytest.raises(SurveyError) as err:
        read_manifest(m)
    assert str(m) in str(err.value)
    for w in words:
        assert w in str(err.value)


@pytest.mark.parametrize("body, words", [
    ('[[records]]\npath = "a.csv"\nsite = "S1"\nkm = 1.0\nrail = "left"\nsensor = "A"\n'
     'train = "RBDe560"\n', ["[[records]] entry 1", "no column(s) 'date'"]),
    ('[[records]]\npath = "a.csv"\nsite = "S1"\nkm = "near the bridge"\nrail = "left"\n'
     'sensor = "A"\ntrain = "RBDe560"\ndate = 2026-03-02\n',
     ["entry 1", "km is 'near the bridge'"]),
    ('title = "x"\n', ["unknown top-level key(s) title"]),
    ('[[records]\n', ["not valid TOML"]),
])
def test_bad_toml_manifest_is_refused(tmp_path, body, words):
    m = write(tmp_path / "survey.toml", body)
    with pytest.raises(SurveyError) as err:
        read_manifest(m)
    assert str(m) in str(err.value)
    for w in words:
        assert w in str(err.value)


def test_missing_manifest_is_refused(tmp_path):
    with pytest.raises(SurveyError, match="cannot read the manifest"):
        read_manifest(tmp_path / "nope.csv")


# --- the batch -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_survey(tmp_path_factory, catalogue):
    """Four sensors, two trains each, and five bad rows."""
    d = tmp_path_factory.mktemp("small")
    locs = line_locations(n_sites=4, planted={2: {"z_void_mm": 1.5}}, seed=3)
    m = write_survey(d, locs, {"RBDe560": catalogue["RBDe560"],
                               "Re460_EWIV": catalogue["Re460_EWIV"]}, date="2026-03-02", seed=3)
    good = m.read_text().splitlines()
    text = (d / good[1].split(",")[0]).read_text()
    records = d / "records"
    write(records / "truncated.csv", text[: len(text) // 3])
    lines = text.splitlines()
    lines[300] = lines[300].split(",")[0] + ",0.12x"          # file line 301
    write(records / "letter.csv", "\n".join(lines) + "\n")
    write(records / "wrong_train.csv", text)
    write(records / "unknown_train.csv", text)
    bad = ["records/truncated.csv,S01,10.000,left,A,RBDe560,2026-03-02",
           "records/letter.csv,S01,10.000,left,A,RBDe560,2026-03-02",
           "records/wrong_train.csv,S01,10.000,left,A,ICE1,2026-03-02",
           "records/gone.csv,S02,10.250,left,A,RBDe560,2026-03-02",
           "records/unknown_train.csv,S02,10.250,left,A,ICE9,2026-03-02"]
    manifest = write(d / "manifest.csv", "\n".join(good + bad) + "\n")
    return d, manifest, locs


@pytest.fixture(scope="module")
def small_run(small_survey, tmp_path_factory):
    d, manifest, _ = small_survey
    db = tmp_path_factory.mktemp("db") / "results.sqlite"
    return db, run_survey(manifest, db, workers=2)


def records_of(db):
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    try:
        return {r["path"] + "|" + r["train"]: dict(r)
                for r in conn.execute("SELECT * FROM records")}
    finally:
        conn.close()


def test_bad_records_are_stored_with_their_reason_and_the_survey_finishes(small_run):
    db, run = small_run
    assert (run.n_rows, run.n_ok, run.n_error, run.n_done_before) == (13, 8, 5, 0)
    recs = records_of(db)
    status = {k: r["status"] for k, r in recs.items()}
    assert list(status.values()).count("ok") == 8
    reason = {k.split("|")[0].split("/")[-1]: r["error"] for k, r in recs.items()
              if r["status"] == "error"}
    assert set(reason) == {"truncated.csv", "letter.csv", "wrong_train.csv", "gone.csv",
                           "unknown_train.csv"}
    for name, words in {"truncated.csv": ["the train is not entirely in the record"],
                        "letter.csv": ["line 301", "0.12x"],
                        "wrong_train.csv": ["train ICE1 has 56 axles"],
                        "gone.csv": ["gone.csv", "cannot read the record file", "line 13"],
                        "unknown_train.csv": ["'ICE9' is not in the catalogue",
                                              "manifest.csv: line 14"]}.items():
        for w in words:
            assert w in reason[name], (name, reason[name])
    conn = open_store(db, create=False)
    s = conn.execute("SELECT * FROM surveys").fetchone()
    assert s["finished_utc"] and s["n_rows"] == 13 and s["label"] == "manifest"
    assert json.loads(s["options_json"])["grouping"] == "vehicle"
    # every fitted record has its axles and groups
    n_axles = conn.execute("SELECT SUM(n_axles) FROM records WHERE status='ok'").fetchone()[0]
    assert conn.execute("SELECT COUNT(*) FROM axles").fetchone()[0] == n_axles
    assert conn.execute("SELECT COUNT(*) FROM groups").fetchone()[0] == 4 * 3 + 4 * 5
    conn.close()


def test_fitted_values_match_the_truth(small_run, small_survey):
    db, _ = small_run
    truth = {(loc.site, loc.sensor): loc for loc in small_survey[2]}
    for r in records_of(db).values():
        if r["status"] == "ok":
            loc = truth[(r["site"], r["sensor"])]
            assert r["stiffness_kN_per_mm"] == pytest.approx(loc.stiffness_kN_per_mm, rel=0.02)
            assert r["z_void_mm"] == pytest.approx(loc.z_void_mm, abs=0.05)


def test_running_again_redoes_nothing(small_run, small_survey):
    db, _ = small_run
    before = records_of(db)
    again = run_survey(small_survey[1], db, workers=2)
    assert (again.survey_id, again.n_done_before, again.n_ok, again.n_error) == (1, 13, 0, 0)
    assert records_of(db) == before


def test_edits_redo_only_what_changed(small_survey, tmp_path, catalogue):
    d, manifest, _ = small_survey
    db = tmp_path / "r.sqlite"
    lines = manifest.read_text().splitlines()[:5]
    (tmp_path / "records").mkdir()
    for line in lines[1:]:
        shutil.copyfile(d / line.split(",")[0], tmp_path / line.split(",")[0])
    d = tmp_path
    m = write(d / "edit.csv", "\n".join(lines) + "\n")
    run_survey(m, db, workers=1)
    first = records_of(db)
    # a km typo fixed and a train corrected: only the train row is fitted again
    lines[1:3] = [x.replace(",10.000,", ",10.001,") for x in lines[1:3]]
    lines[2] = lines[2].replace(",Re460_EWIV,", ",RBDe560,")
    write(m, "\n".join(lines) + "\n")
    run = run_survey(m, db, workers=1)
    assert (run.n_done_before, run.n_ok + run.n_error, run.n_removed) == (3, 1, 1)
    now = records_of(db)
    k1 = lines[1].split(",")[0] + "|RBDe560"
    assert now[k1]["km"] == 10.001 and now[k1]["finished_utc"] == first[k1]["finished_utc"]
    assert now[lines[2].split(",")[0] + "|RBDe560"]["status"] == "error"   # wrong train now
    # a record file whose content changed is fitted again
    rec = d / lines[3].split(",")[0]
    rec.write_text(rec.read_text().replace("# trackid record 1", "# trackid record 1\n# x: 1"))
    run = run_survey(m, db, workers=1)
    assert (run.n_ok, run.n_removed) == (1, 1)


def test_retry_errors_fits_only_the_error_rows(small_run, small_survey, tmp_path):
    db, _ = small_run
    copy = tmp_path / "copy.sqlite"
    src = sqlite3.connect(db)
    src.backup(sqlite3.connect(copy))
    src.close()
    run = run_survey(small_survey[1], copy, workers=2, retry_errors=True)
    assert (run.n_done_before, run.n_ok, run.n_error) == (8, 0, 5)


def test_other_options_are_another_survey(small_survey, tmp_path):
    d, manifest, _ = small_survey
    lines = manifest.read_text().splitlines()[:3]
    m = write(d / "two.csv", "\n".join(lines) + "\n")
    db = tmp_path / "r.sqlite"
    a = run_survey(m, db, workers=1)
    b = run_survey(m, db, workers=1, options=FitOptions(grouping="train"))
    assert (a.survey_id, b.survey_id, b.n_done_before, b.n_ok) == (1, 2, 0, 2)


# --- diagnosis hook --------------------------------------------------------------------

def test_diagnose_hook_stores_verdict_and_findings(small_survey, tmp_path, monkeypatch,
                                                   catalogue):
    """With a stand-in trackid.diagnose, the worker calls it and the store keeps its findings."""
    calls = []

    def diagnose(fit_result):
        calls.append(fit_result.train)
        return {"schema": "trackid.diagnose/1", "verdict": "void_zone", "findings": [
            {"cause": "void_zone", "parameters": {"z_void_mm": 1.5, "length_m": 2.0},
             "rms_before_mm": 0.03, "rms_after_mm": 0.006, "delta_bic": -812.0,
             "holdout_rms_before_mm": 0.033, "holdout_rms_after_mm": 0.007}]}

    monkeypatch.setitem(sys.modules, "trackid.diagnose",
                        types.SimpleNamespace(diagnose=diagnose))
    assert survey.diagnose_available()
    d, manifest, _ = small_survey
    path = d / manifest.read_text().splitlines()[1].split(",")[0]
    result = survey.fit_task(FitTask(1, str(path), catalogue["RBDe560"], None, None,
                                     FitOptions(diagnose=True)))
    assert result["status"] == "ok" and calls == ["RBDe560"]
    conn = open_store(tmp_path / "r.sqlite")
    conn.execute("INSERT INTO surveys (label, manifest_path, manifest_sha256, options_json, "
                 "toolkit_version, n_rows, started_utc) VALUES ('x', 'm', 'h', '{}', 'v', 1, 't')")
    conn.execute("INSERT INTO records (survey_id, row_key, manifest_row, path, site, km, rail, "
                 "sensor, train, date, status) VALUES (1, 'k', 2, 'p', 'S', 1, 'l', 'A', 'T', "
                 "'2026-03-02', 'pending')")
    assert store_result(conn, 1, result)
    r = conn.execute("SELECT verdict, diagnosis_json FROM records").fetchone()
    assert r["verdict"] == "void_zone"
    assert json.loads(r["diagnosis_json"])["schema"] == "trackid.diagnose/1"
    f = conn.execute("SELECT * FROM findings").fetchone()
    assert (f["cause"], f["delta_bic"], json.loads(f["parameters_json"])["length_m"]) == (
        "void_zone", -812.0, 2.0)
    assert json.loads(f["finding_json"])["holdout_rms_after_mm"] == 0.007
    conn.close()


# --- command line and progress ---------------------------------------------------------

def test_command_line_survey_export_report(small_survey, tmp_path, capsys):
    d, manifest, _ = small_survey
    lines = manifest.read_text().splitlines()
    m = write(d / "cli.csv", "\n".join(lines[:3] + lines[-2:-1]) + "\n")
    db = tmp_path / "r.sqlite"
    assert cli_main(["survey", str(m), "--db", str(db), "--workers", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "3 records; 0 done before, 2 fitted, 1 not fitted" in out
    assert "peak memory per worker" in out and "trackid report" in out
    assert cli_main(["export", "--db", str(db), "--out", str(tmp_path / "csv")]) == 0
    assert sorted(p.name for p in (tmp_path / "csv").iterdir()) == [
        "axles.csv", "findings.csv", "groups.csv", "records.csv", "surveys.csv"]
    capsys.readouterr()
    assert cli_main(["report", "--db", str(db), "--out", str(tmp_path / "r.html")]) == 0
    assert "1 record(s) not fitted" in capsys.readouterr().out
    assert cli_main(["report", "--db", str(db)]) == 2
    assert "expected --out" in capsys.readouterr().err
    assert cli_main(["export", "--db", str(tmp_path / "none.sqlite"), "--out",
                            str(tmp_path)]) == 2
    assert "no results store" in capsys.readouterr().err
    bad = write(tmp_path / "bad.csv", HEADER + "\na.csv,S1,x,left,A,RBDe560,2026-03-02\n")
    assert cli_main(["survey", str(bad), "--db", str(db)]) == 2
    assert f"{bad}: line 2: km is 'x'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli_main(["survey", str(m), "--db", str(db), "--workers", "0"])


def test_progress_bar_on_a_log_and_on_a_terminal():
    log = io.StringIO()
    bar = survey.ProgressBar(log)
    bar.start(20, done=5)
    for i in range(15):
        bar.advance({"status": "error" if i == 3 else "ok"})
    bar.close()
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("[#######") and "5/20 records" in lines[0]
    assert lines[-1].startswith("[" + "#" * 30 + "]") and "20/20 records, 1 errors" in lines[-1]
    assert 4 <= len(lines) <= 9          # one line per tenth, not one per record

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    bar = survey.ProgressBar(tty)
    bar.start(3)
    for _ in range(3):
        bar.advance({"status": "ok"})
    bar.close()
    assert tty.getvalue().startswith("\r[") and tty.getvalue().endswith("\n")
    assert "3/3 records" in tty.getvalue().split("\r")[-1]


def test_run_survey_refuses_a_train_file_that_is_not_a_train(tmp_path, catalogue):
    """A bad train file is that row's error, with the manifest row named."""
    rec = tmp_path / "r.csv"
    from trackid import synth

    write_record(rec, synth.elastic_line_record(catalogue["RBDe560"], speed_m_s=30, L_m=0.7))
    write(tmp_path / "t.toml", "id = 3\n")
    m = write(tmp_path / "m.csv", HEADER + "\nr.csv,S1,1.0,left,A,t.toml,2026-03-02\n")
    run = run_survey(m, tmp_path / "r.sqlite", workers=1)
    assert run.n_error == 1
    err = records_of(tmp_path / "r.sqlite")["r.csv|t.toml"]["error"]
    assert "m.csv: line 2" in err and "t.toml" in err


def test_a_record_of_two_sensors_is_listed_once_per_channel(tmp_path, catalogue):
    from trackid import synth

    train = catalogue["RBDe560"]
    ref = synth.elastic_line_record(train, speed_m_s=30, L_m=0.70, seed=1)
    void = synth.elastic_line_record(train, speed_m_s=30, L_m=0.72, z_void_m=1.2e-3, seed=2)
    both = replace(ref, channels={"ref": ref.channels["deflection"],
                                  "void": void.channels["deflection"]},
                   valid={"ref": ref.valid["deflection"], "void": void.valid["deflection"]},
                   sensor_x_m={"ref": 0.0, "void": 0.0})
    write_record(tmp_path / "two.csv", both)
    m = write(tmp_path / "m.csv", HEADER + ",channel\n"
              "two.csv,S1,1.000,left,ref,RBDe560,2026-03-02,ref\n"
              "two.csv,S1,1.009,left,void,RBDe560,2026-03-02,void\n")
    run = run_survey(m, tmp_path / "r.sqlite", workers=1)
    assert (run.n_ok, run.n_error) == (2, 0)
    conn = open_store(tmp_path / "r.sqlite", create=False)
    recs = {r["sensor"]: r for r in conn.execute("SELECT * FROM records")}
    conn.close()
    assert recs["void"]["z_void_mm"] == pytest.approx(1.2, abs=0.05)
    assert recs["ref"]["z_void_mm"] == pytest.approx(0.0, abs=0.05)
    assert recs["void"]["channel_fitted"] == "void"
    # without a channel the row is refused: one row is one sensor
    write(m, HEADER + "\ntwo.csv,S1,1.000,left,ref,RBDe560,2026-03-02\n")
    run = run_survey(m, tmp_path / "r2.sqlite", workers=1)
    err = list(records_of(tmp_path / "r2.sqlite").values())[0]["error"]
    assert "2 channels (ref, void)" in err and "'channel' column" in err


def test_a_direction_given_in_the_manifest_reaches_the_fit(tmp_path, catalogue):
    from trackid import synth

    # six Sgns wagons loaded unequally running reverse: the axle pattern is the
    # same either way round, and without the direction the loads go to the
    # wagons in the other order (as in test_identify)
    train = catalogue["Sgns_freight"]
    loads = train.nominal_wheel_loads_N * np.array([1.0, 0.3, 1.0, 0.8, 0.3, 0.6])[train.axle_vehicle]
    rec = synth.elastic_line_record(train, speed_m_s=20.0, L_m=0.75, wheel_loads_N=loads,
                                    direction="reverse", seed=1)
    write_record(tmp_path / "found.csv", rec)
    shutil.copyfile(tmp_path / "found.csv", tmp_path / "given.csv")
    m = write(tmp_path / "m.csv", HEADER + ",direction\n"
              "found.csv,S1,1.000,left,A,Sgns_freight,2026-03-02,\n"
              "given.csv,S1,1.000,right,A,Sgns_freight,2026-03-02,reverse\n")
    run = run_survey(m, tmp_path / "r.sqlite", workers=1)
    assert (run.n_ok, run.n_error) == (2, 0)
    conn = open_store(tmp_path / "r.sqlite", create=False)
    try:
        recs = {r["path"]: dict(r) for r in conn.execute("SELECT * FROM records")}
        error = {p: np.abs(np.array([a[0] for a in conn.execute(
            "SELECT wheel_load_kN FROM axles WHERE record_id=? ORDER BY axle",
            (recs[p]["record_id"],))]) * 1e3 / loads - 1).max() for p in recs}
    finally:
        conn.close()
    assert (recs["found.csv"]["direction_given"], recs["found.csv"]["direction"]) == (None, "forward")
    assert (recs["given.csv"]["direction_given"], recs["given.csv"]["direction"]) == ("reverse",
                                                                                      "reverse")
    assert error["found.csv"] > 0.5 and error["given.csv"] < 0.01
