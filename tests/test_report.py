"""Reports on a generated line: the planted soft spots and voids are flagged, exactly,
with numbers within the fit's tolerances; bad records are listed with their reasons;
a second survey shows the trend; HTML stands alone and the PDF is written."""
import dataclasses
import re
import sqlite3

import numpy as np
import pandas as pd
import pytest

from trackid import report as rp
from trackid.store import SurveyError
from trackid.survey import run_survey
from trackid.survey_synth import line_locations, write_survey
from trackid.trains import CATALOGUE_DIR, load_train

#: Planted on a line of 13 sites at km 10.00-13.00, typical stiffness 150 kN/mm (+-4 %),
#: sound voids below 0.4 mm. Site index -> what is planted.
PLANTED = {3: {"stiffness_kN_per_mm": 110.0},                                  # soft, km 10.75
           6: [{"sensor": "ref"},                                               # km 11.50
               {"sensor": "void", "km_offset_m": 9.0, "z_void_mm": 1.6}],      # void, km 11.509
           9: {"stiffness_kN_per_mm": 118.0, "z_void_mm": 1.3},                # both, km 12.25
           11: {"stiffness_kN_per_mm": 133.0, "z_void_mm": 0.8}}               # near miss
FLAGGED = {("S04", "A"): (True, False), ("S07", "void"): (False, True),
           ("S10", "A"): (True, True)}


def bad_rows(d):
    """A truncated file, a non-numeric cell, a wrong train, a missing file."""
    good = sorted((d / "records").glob("S02_A_left_RBDe560_*.csv"))[0]
    text = good.read_text()
    # cut in the middle of a line, after its time stamp, as a copy that broke off
    (d / "records" / "cut.csv").write_text(text[: text.index(",", len(text) // 2)])
    lines = text.splitlines()
    lines[500] = lines[500].split(",")[0] + ",1.2.3"
    (d / "records" / "cell.csv").write_text("\n".join(lines) + "\n")
    (d / "records" / "wrong.csv").write_text(text)
    return ["records/cut.csv,S02,10.250,left,A,RBDe560,2026-03-02",
            "records/cell.csv,S02,10.250,left,A,RBDe560,2026-03-02",
            "records/wrong.csv,S02,10.250,left,A,Sgns_freight,2026-03-02",
            "records/missing.csv,S03,10.500,left,A,RBDe560,2026-03-02"]


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    """42 good records (3 trains at 14 sensors), 3 on the right rail, 4 bad ones."""
    d = tmp_path_factory.mktemp("line")
    (d / "trains").mkdir()
    (d / "trains" / "sgns4.toml").write_text(
        (CATALOGUE_DIR / "Sgns_freight.toml").read_text().replace("count = 6", "count = 4")
        .replace('id = "Sgns_freight"', 'id = "Sgns4"'))
    trains = {"RBDe560": load_train("RBDe560"), "Re460_EWIV": load_train("Re460_EWIV"),
              "trains/sgns4.toml": load_train(d / "trains" / "sgns4.toml")}
    left = line_locations(n_sites=13, km_start=10.0, spacing_km=0.25, planted=PLANTED, seed=5)
    right = line_locations(n_sites=3, km_start=10.0, spacing_km=0.25, rail="right", seed=6)
    m = write_survey(d, left, trains, date="2026-03-02", seed=1)
    m_right = write_survey(d, right, {"RBDe560": trains["RBDe560"]}, date="2026-03-03", seed=2,
                           manifest_name="right.csv")
    lines = m.read_text().splitlines() + m_right.read_text().splitlines()[1:] + bad_rows(d)
    m.write_text("\n".join(lines) + "\n")
    db = d / "results.sqlite"
    run = run_survey(m, db, workers=2, label="March 2026")
    return {"dir": d, "manifest": m, "db": db, "run": run, "locations": left + right,
            "trains": trains}


@pytest.fixture(scope="module")
def report(line):
    return rp.build_report(line["db"])


def test_survey_of_the_line_finishes_with_its_bad_records(line):
    run = line["run"]
    assert (run.n_rows, run.n_ok, run.n_error) == (49, 45, 4)


def test_flags_exactly_the_planted_spots(report):
    flags = report.flags
    got = {(f.site, f.sensor): (bool(f.soft), bool(f.voided)) for f in flags.itertuples()}
    assert got == FLAGGED
    assert set(flags["km"]) == {10.75, 11.509, 12.25}


def test_numbers_match_the_planted_truth(report, line):
    truth = {(x.site, x.rail, x.sensor): x for x in line["locations"]}
    cur = report.current
    assert len(cur) == len(truth) == 17
    for r in cur.itertuples():
        t = truth[(r.site, r.rail, r.sensor)]
        assert r.km == t.km
        assert r.stiffness_kN_per_mm == pytest.approx(t.stiffness_kN_per_mm, rel=0.02)
        assert abs(r.z_void_mm - t.z_void_mm) < 0.05
        # the truth within the stated band (2 sigma), or the band within the 2 % tolerance
        band = rp.BAND_SIGMA * r.stiffness_se_kN_per_mm
        assert abs(r.stiffness_kN_per_mm - t.stiffness_kN_per_mm) < max(
            band, 0.02 * t.stiffness_kN_per_mm)
    median = np.median([x.stiffness_kN_per_mm for x in truth.values()])
    assert cur["line_median_kN_per_mm"].iloc[0] == pytest.approx(median, rel=0.02)


def test_report_lists_each_bad_record_with_its_reason(report, tmp_path):
    bad = report.bad.set_index("path")["error"]
    assert set(bad.index) == {"records/cut.csv", "records/cell.csv", "records/wrong.csv",
                              "records/missing.csv"}
    assert "line 501" in bad["records/cell.csv"] and "1.2.3" in bad["records/cell.csv"]
    assert re.search(r"cut.csv: line \d+: found 1 fields; expected 2", bad["records/cut.csv"])
    assert "Sgns_freight" in bad["records/wrong.csv"]
    assert "cannot read the record file" in bad["records/missing.csv"]
    page = rp.write_html(report, tmp_path / "r.html").read_text()
    for path, reason in bad.items():
        assert path in page
        assert reason.replace("'", "&#x27;").replace('"', "&quot;") in page


def test_html_is_self_contained_and_shows_every_section(report, line, tmp_path):
    page = rp.write_html(report, tmp_path / "r.html").read_text()
    assert not re.search(r'(src|href)="(?!data:|#)', page)          # nothing to fetch
    assert page.count('src="data:image/png;base64,') == 3 + len(FLAGGED)   # + evidence
    for heading in ("Flagged locations", "Stiffness along the line", "Void depth along the line",
                    "Overview by site and sensor", "Axle loads by train type",
                    "Evidence for the flagged locations", "Records that could not be fitted",
                    "Surveys and method"):
        assert f"<h2>{heading}" in page
    assert "Trend between surveys" not in page                     # one survey only
    for site in ("S04", "S07", "S10"):
        assert f'href="#evidence-{site}-left-' in page
    assert "Sgns4" in page and "March 2026" in page


def test_evidence_shows_the_fit_of_a_record_at_each_flag(report):
    assert len(report.evidence) == len(FLAGGED)
    for ev in report.evidence:
        assert ev.figure is not None and not ev.note
        assert (ev.record["site"], ev.record["sensor"]) == (ev.flag["site"], ev.flag["sensor"])


def test_pdf_has_the_same_content(report, tmp_path):
    path = rp.write_pdf(report, tmp_path / "r.pdf")
    data = path.read_bytes()
    assert data.startswith(b"%PDF")
    pages = len(re.findall(rb"/Type\s*/Page[^s]", data))
    # title, flags, 3 figures and tables, overview, axles figure and table, 3 evidence,
    # bad records, surveys
    assert pages >= 11


def test_thresholds_are_configurable(line):
    strict = rp.build_report(line["db"], stiffness_drop=0.10, void_mm=0.7, evidence=False)
    got = {(f.site, f.sensor) for f in strict.flags.itertuples()}
    assert got == set(FLAGGED) | {("S12", "A")}                    # the near miss


def test_evidence_says_when_the_record_file_changed(line, tmp_path):
    copy = tmp_path / "copy.sqlite"
    src = sqlite3.connect(line["db"])
    src.backup(dst := sqlite3.connect(copy))
    dst.execute("UPDATE records SET file_sha256='0' WHERE site='S07' AND sensor='void'")
    dst.commit()
    dst.close()
    src.close()
    rep = rp.build_report(copy)
    ev = [e for e in rep.evidence if e.flag["site"] == "S07"][0]
    assert ev.figure is None and "missing or changed since the survey" in ev.note


@pytest.fixture(scope="module")
def two_surveys(line, tmp_path_factory):
    """Six months on: the void at S07 deepened, S04 softened, the rest unchanged."""
    d = tmp_path_factory.mktemp("september")
    db = d / "results.sqlite"
    src = sqlite3.connect(line["db"])
    src.backup(dst := sqlite3.connect(db))
    dst.close()
    src.close()
    later = []
    for x in line["locations"]:
        if (x.site, x.sensor) == ("S07", "void"):
            x = dataclasses.replace(x, z_void_mm=2.4)
        elif x.site == "S04":
            x = dataclasses.replace(x, stiffness_kN_per_mm=100.0)
        later.append(x)
    m = write_survey(d, later, {"RBDe560": line["trains"]["RBDe560"]}, date="2026-09-14",
                     seed=9, manifest_name="september.csv")
    run_survey(m, db, workers=2, label="September 2026")
    return rp.build_report(db), later


def test_trend_between_surveys(two_surveys, tmp_path):
    rep, later = two_surveys
    assert list(rep.surveys["label"]) == ["March 2026", "September 2026"]
    trend = rep.trend.set_index(["site", "sensor"])
    assert len(trend) == 17 and (trend["after"] == "September 2026").all()
    worse = set(trend.index[trend["worsening"]])
    assert worse == {("S04", "A"), ("S07", "void")}
    assert trend.loc[("S07", "void"), "z_void_change_mm"] == pytest.approx(0.8, abs=0.07)
    assert trend.loc[("S04", "A"), "stiffness_change_pct"] == pytest.approx(
        100 * (100 / 110 - 1), abs=2.0)
    # the current state is the later survey
    cur = rep.current.set_index(["site", "sensor"])
    assert (cur["label"] == "September 2026").all()
    assert cur.loc[("S07", "void"), "z_void_mm"] == pytest.approx(2.4, abs=0.05)
    page = rp.write_html(rep, tmp_path / "r.html").read_text()
    assert "<h2>Trend between surveys" in page and "March 2026 → September 2026" in page
    assert rp.write_pdf(rep, tmp_path / "r.pdf").stat().st_size > 50_000
    only = rp.build_report(rep.db, surveys=["March 2026"], evidence=False)
    assert list(only.surveys["label"]) == ["March 2026"] and only.trend.empty
    with pytest.raises(SurveyError, match="no survey 'June'; the store has 1 \\(March 2026\\)"):
        rp.build_report(rep.db, surveys=["June"])


# --- the numbers behind the report, on small tables ------------------------------------

def test_combine_estimates_takes_the_larger_of_fit_and_scatter_errors():
    assert rp.combine_estimates([100.0], [1.0]) == (100.0, 1.0)
    mean, se = rp.combine_estimates([100.0, 102.0], [0.1, 0.1])
    assert mean == 101.0 and se == pytest.approx(np.std([100, 102], ddof=1) / np.sqrt(2))
    mean, se = rp.combine_estimates([100.0, 100.0], [3.0, 4.0])
    assert se == pytest.approx(5.0 / 2)
    assert np.isnan(rp.combine_estimates([], [])[0])


def test_flag_thresholds_on_a_table():
    cur = pd.DataFrame({"site": list("abcd"), "rail": "l", "sensor": "A", "km": [1, 2, 3, 4],
                        "stiffness_kN_per_mm": [100.0, 86.0, 84.0, 100.0],
                        "stiffness_se_kN_per_mm": 1.0, "z_void_mm": [0.0, 0.0, 0.0, 1.0],
                        "z_void_se_mm": 0.01, "line_median_kN_per_mm": 100.0})
    flags = rp.flag_locations(cur, stiffness_drop=0.15, void_mm=1.0)
    assert list(flags["site"]) == ["c", "d"]
    assert "16 % below the line median 100.0 kN/mm" in flags["reason"].iloc[0]
    assert flags["reason"].iloc[1] == "void: 1.00 mm (threshold 1.00 mm)"
    with pytest.raises(ValueError, match="fraction"):
        rp.build_report("x.sqlite", stiffness_drop=15)


def test_loads_the_data_do_not_determine_stay_out_of_the_load_statistics():
    # a gap took one wheel's basin: its load (from its neighbours' tails) is
    # 0.0 kN with a standard error of 135 kN and must not set the maximum
    axles = pd.DataFrame({"record_id": [1, 1, 1, 2, 2, 3], "train_id": ["T"] * 5 + ["U"],
                          "vehicle": 0, "status": ["ok"] * 5 + ["ok"],
                          "wheel_load_kN": [60.0, 62.0, 0.0, 64.0, 300.0, 70.0],
                          "wheel_load_se_kN": [0.3, 0.3, 135.0, 0.4, 90.0, 40.0]})
    kept, left_out = rp.determined_loads(axles)
    assert left_out == 3 and list(kept["wheel_load_kN"]) == [60.0, 62.0, 64.0]
    table = rp._axle_table(axles)
    assert table.columns[3] == "left out (SE > 5 %)"
    t, u = table.rows
    assert t[:4] == ["T", "2", "3", "2"] and t[6] == "64.0" and t[7] == "128.0"
    assert u == ["U", "0", "0", "1", "–", "–", "–", "–"]
    rp.figure_axle_loads(axles, {})
