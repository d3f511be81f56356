"""The crash hunt's cases, its check of the documents and its summary."""
import json

import numpy as np
import pytest

from trackid import hunt


def test_cases_are_reproducible_and_reach_beyond_the_ranges():
    assert hunt.hunt_case(5) == hunt.hunt_case(5)
    cases = [hunt.hunt_case(i) for i in range(400)]
    depths = [s["z_void_mm"] for c, _, _, s in cases if c == "void_zone" and "z_void_mm" in s]
    assert max(depths) > 4.0            # the generator draws 0.5-4 mm
    assert sum(s.get("vehicles") == 99 for *_, s in cases) > 50
    assert {n if isinstance(n, str) else "30um" for _, _, n, _ in cases} == {"5um", "15um", "30um"}


def test_non_finite_fields_are_found_by_their_path():
    doc = {"a": 1.0, "b": [{"c": float("nan")}, {"c": 2.0}], "d": (np.float64(np.inf),), "e": "nan"}
    assert hunt.non_finite_fields(doc, "x") == {"x.b[].c", "x.d[]"}


@pytest.mark.parametrize("i, verdict", [(4, "track_grid_resonance"), (45, "sensor_base_motion")])
def test_a_case_is_fitted_diagnosed_plotted_and_verified_with_standard_json(i, verdict):
    # case 4: a track grid at 15 um (every fourth case is plotted); case 45:
    # the reference beam's ground moving, at 30 um (every fifth is verified)
    case = hunt.run_hunt_case(i)
    assert case["status"] == "ok" and case["non_finite"] == []
    assert case["verdict"] == verdict and case["right"]
    json.dumps(case, allow_nan=False)


def test_the_summary_counts_and_names_refusals_and_bugs(tmp_path, capsys):
    cases = [{"i": 0, "cause": "clean", "noise": "5um", "sizes": {}, "status": "ok", "verdict": "none",
              "right": True, "diagnose_s": 3.0, "non_finite": ["diagnosis.x"]},
             {"i": 1, "cause": "void_zone", "noise": "15um", "sizes": {"z_void_mm": 7.0},
              "status": "refused", "stage": "fit", "error": "r.csv: record does not match the train"},
             {"i": 2, "cause": "clean", "noise": "30um", "sizes": {}, "status": "bug", "stage": "diagnose",
              "error": "Traceback (most recent call last):\n  ...\nZeroDivisionError: division by zero\n"}]
    log = tmp_path / "h.jsonl"
    log.write_text("".join(json.dumps(c) + "\n" for c in cases))
    assert hunt.main(["--summarise", str(log)]) == 0
    text = capsys.readouterr().out
    assert "3 cases: 1 bug, 1 ok, 1 refused" in text
    assert "non-finite fields: diagnosis.x (1)" in text
    assert "refused at fit: case 1 void_zone 15um" in text and "does not match the train" in text
    assert "bug at diagnose: case 2" in text and "ZeroDivisionError: division by zero" in text
    assert "clean 1/1" in text
