"""Tests of reading, validating and writing measurement records (trackid.io)."""
import json

import numpy as np
import pytest

from trackid.io import check_coverage, missing_near, read_record, write_record
from trackid.record import Record, RecordError

FS = 2400.0


def write(tmp_path, text, name="rec.csv", encoding="utf-8"):
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


def table(time_s, *columns, header="time_s,deflection_mm", sep=",", comma=False):
    """CSV text of a header row and rows of numbers printed to 6 decimals."""
    def cell(v):
        if np.isnan(v):
            return ""
        text = f"{v:.6f}"
        return text.replace(".", ",") if comma else text
    rows = [sep.join(cell(v) for v in row) for row in zip(time_s, *columns)]
    return header + "\n" + "\n".join(rows) + "\n"


def basin(n=200, fs=FS, depth_mm=0.6):
    """Time [s] and a smooth deflection basin [mm] with no flat top or bottom."""
    t = np.arange(n) / fs
    centre, width = t[n // 2], 0.02
    return t, depth_mm * np.exp(-((t - centre) / width) ** 2) + 1e-4 * np.sin(7 * t)


def refusal(path):
    with pytest.raises(RecordError) as info:
        read_record(path)
    return str(info.value)


# --- formats -------------------------------------------------------------------------------

def test_design_example_reads_in_si_with_metadata(tmp_path):
    path = write(tmp_path, "# trackid record 1\n# site: Example line km 12.345\n# rail: left\n"
                           "# sampling_rate_hz: 2400\n# train: ICE1\n# speed_kmh: 110\n"
                           "time_s,deflection_mm\n"
                           "0.000000,0.0012\n0.000417,0.0013\n0.000833,0.0014\n")
    rec = read_record(path)
    assert rec.channel_names == ["deflection"]
    np.testing.assert_allclose(rec.channels["deflection"], [1.2e-6, 1.3e-6, 1.4e-6], rtol=1e-12)
    np.testing.assert_allclose(rec.time, [0.0, 0.000417, 0.000833])
    assert rec.sampling_rate_hz == 2400.0
    assert rec.metadata["site"] == "Example line km 12.345"
    assert rec.metadata["rail"] == "left" and rec.metadata["train"] == "ICE1"
    assert rec.metadata["speed_kmh"] == 110
    assert rec.valid["deflection"].all()
    assert rec.source == str(path)
    assert "deflection: converted from mm to m" in rec.notes


def test_values_stay_as_read_apart_from_unit(tmp_path):
    t, z = basin()
    path = write(tmp_path, "# sampling_rate_hz: 2400\n" + table(t, z))
    rec = read_record(path)
    printed = np.array([float(f"{v:.6f}") for v in z])
    np.testing.assert_allclose(rec.channels["deflection"], printed * 1e-3, rtol=1e-15, atol=0)


def test_round_trip(tmp_path):
    t = np.arange(500) / FS
    void = 2.0e-3 * np.exp(-((t - 0.1) / 0.01) ** 2) + 1.234567891e-6
    ref = -0.3e-3 * np.exp(-((t - 0.12) / 0.01) ** 2)
    void[[10, 11, 300]] = np.nan
    rec = Record(time=t, channels={"void": void, "ref": ref},
                 valid={"void": np.isfinite(void), "ref": np.isfinite(ref)},
                 sampling_rate_hz=FS, sensor_x_m={"void": 0.0, "ref": -9.0},
                 metadata={"site": "Example line km 12.345", "rail": "left", "train": "ICE1"})
    path = write_record(tmp_path / "out.csv", rec)
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0] == "# trackid record 1"
    assert "# sampling_rate_hz: 2400" in lines
    assert "# sensor_x_m: void=0.0, ref=-9.0" in lines
    assert "time_s,void_mm,ref_mm" in lines
    data = lines[lines.index("time_s,void_mm,ref_mm") + 1:]
    assert " " not in "".join(data)
    assert data[10].split(",")[1] == "" and data[10].split(",")[2] != ""   # NaN as empty
    assert data[0] == "0.000000,0.001235,-0.000000"                        # 6 decimals

    back = read_record(path)
    assert back.channel_names == ["void", "ref"]
    assert back.sampling_rate_hz == FS
    assert back.sensor_x_m == {"void": 0.0, "ref": -9.0}
    assert {k: back.metadata[k] for k in ("site", "rail", "train")} == rec.metadata
    np.testing.assert_allclose(back.time, t, rtol=0, atol=0.5e-6)
    for name in ("void", "ref"):
        np.testing.assert_array_equal(np.isnan(back.channels[name]),
                                      np.isnan(rec.channels[name]))
        np.testing.assert_allclose(back.channels[name], rec.channels[name], rtol=0,
                                   atol=0.5e-9 + 1e-18, equal_nan=True)
        np.testing.assert_array_equal(back.valid[name], rec.valid[name])


@pytest.mark.parametrize("unit, scale, atol", [("um", 1e6, 0.5e-9), ("m", 1.0, 0.5e-9)])
def test_round_trip_other_units(tmp_path, unit, scale, atol):
    t, z = basin()
    rec = Record(time=t, channels={"z": z * 1e-3}, valid={"z": np.ones(t.size, bool)},
                 sampling_rate_hz=FS)
    path = write_record(tmp_path / "out.csv", rec, unit=unit)
    assert f"time_s,z_{unit}" in path.read_text()
    np.testing.assert_allclose(read_record(path).channels["z"], z * 1e-3, rtol=0, atol=atol)


def test_sidecar_supplements_header(tmp_path):
    t, z = basin()
    path = write(tmp_path, "# site: km 3\n" + table(t, z), name="pass1.csv")
    (tmp_path / "pass1.json").write_text(json.dumps(
        {"sampling_rate_hz": 2400, "train": "ICE1", "sensor_x_m": {"deflection": 1.5}}))
    rec = read_record(path)
    assert rec.metadata["train"] == "ICE1" and rec.metadata["site"] == "km 3"
    assert rec.sampling_rate_hz == 2400.0
    assert rec.sensor_x_m == {"deflection": 1.5}
    assert any("pass1.json" in n for n in rec.notes)


def test_sidecar_agreeing_with_header_is_fine(tmp_path):
    t, z = basin()
    path = write(tmp_path, "# sampling_rate_hz: 2400\n# train: ICE1\n" + table(t, z))
    (tmp_path / "rec.json").write_text(json.dumps({"sampling_rate_hz": 2400.0,
                                                   "train": "ICE1"}))
    assert read_record(path).metadata["train"] == "ICE1"


def test_sidecar_conflict_names_both_places(tmp_path):
    t, z = basin()
    path = write(tmp_path, "# trackid record 1\n# train: ICE1\n" + table(t, z))
    (tmp_path / "rec.json").write_text(json.dumps({"train": "ICE3"}))
    msg = refusal(path)
    assert "rec.csv" in msg and "rec.json" in msg
    assert "'train'" in msg and "ICE1" in msg and "ICE3" in msg
    assert "line 2" in msg
    assert "expected the same value" in msg


def test_sidecar_that_is_not_json_is_refused(tmp_path):
    t, z = basin()
    path = write(tmp_path, table(t, z))
    (tmp_path / "rec.json").write_text('{"train": "ICE1",\n "rail" "left"}')
    msg = refusal(path)
    assert "rec.json" in msg and "line 2" in msg and "expected a JSON object" in msg


def test_semicolon_with_decimal_comma(tmp_path):
    t, z = basin()
    text = table(t, z, header="Zeit [s];Weg [mm]", sep=";", comma=True)
    assert "0,000417;" in text
    path = write(tmp_path, "# sampling_rate_hz: 2400\n" + text, encoding="cp1252")
    rec = read_record(path)
    assert rec.channel_names == ["Weg"]
    np.testing.assert_allclose(rec.channels["Weg"], np.round(z, 6) * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(rec.time, np.round(t, 6), rtol=0, atol=1e-15)
    assert any("decimal commas" in n for n in rec.notes)


def test_catman_suffix_header_with_micro_sign_in_cp1252(tmp_path):
    t, z = basin()
    path = write(tmp_path, table(t, z * 1e3, header="Zeit_s;Weg_µm", sep=";", comma=True),
                 encoding="cp1252")
    rec = read_record(path)
    np.testing.assert_allclose(rec.channels["Weg"], np.round(z * 1e3, 6) * 1e-6, rtol=1e-12)
    assert "Weg: converted from µm to m" in rec.notes


def test_catman_trailing_separators_and_crlf(tmp_path):
    text = "Zeit [s];Weg [mm];\r\n0,000000;0,10;\r\n0,000417;0,20;\r\n0,000833;;\r\n"
    rec = read_record(write(tmp_path, text))
    np.testing.assert_allclose(rec.channels["Weg"], [1e-4, 2e-4, np.nan], rtol=1e-12)
    bad = refusal(write(tmp_path, text.replace("0,20;", "0,2x;")))
    assert "line 3, column 'Weg [mm]'" in bad and "'0,2x'" in bad


def test_decimal_comma_refused_with_comma_separator(tmp_path):
    path = write(tmp_path, "time_s,deflection_mm\n0.000000,0.1\n0.000417,0,2\n")
    msg = refusal(path)
    assert "rec.csv" in msg and "line 3" in msg
    assert "found 3 fields; expected 2" in msg and "';' separators" in msg


@pytest.mark.parametrize("header, factor", [
    ("time_s,deflection_um", 1e-6),
    ("time_s,deflection_µm", 1e-6),
    ("time [s],deflection [µm]", 1e-6),
    ("t_s,deflection (µm)", 1e-6),
    ("time_s,deflection_m", 1.0),
    ("time_s,deflection in mm", 1e-3),
    ("Zeit [s],deflection [mm]", 1e-3),
])
def test_length_units_convert_to_m(tmp_path, header, factor):
    t, z = basin()
    rec = read_record(write(tmp_path, table(t, z, header=header)))
    assert rec.channel_names == ["deflection"]
    np.testing.assert_allclose(rec.channels["deflection"], np.round(z, 6) * factor, rtol=1e-12)


def test_time_in_ms_converts_to_s(tmp_path):
    t, z = basin()
    rec = read_record(write(tmp_path, table(t * 1e3, z, header="time_ms,deflection_mm")))
    np.testing.assert_allclose(rec.time, np.round(t * 1e3, 6) * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(rec.sampling_rate_hz, FS, rtol=1e-4)
    assert "time: converted from ms to s" in rec.notes


def test_multichannel_with_sensor_positions(tmp_path):
    t, z = basin()
    text = ("# sensor_x_m: void=0.0, ref=-9.0\n"
            + table(t, 3 * z, z, header="time_s,void_mm,ref_mm"))
    rec = read_record(write(tmp_path, text))
    assert rec.channel_names == ["void", "ref"]
    assert rec.sensor_x_m == {"void": 0.0, "ref": -9.0}
    np.testing.assert_allclose(rec.channels["void"], np.round(3 * z, 6) * 1e-3, rtol=1e-12)
    np.testing.assert_allclose(rec.channels["ref"], np.round(z, 6) * 1e-3, rtol=1e-12)
    assert rec.select("ref").sensor_x_m == {"ref": -9.0}


def test_unknown_sensor_name_refused(tmp_path):
    t, z = basin()
    text = "# sensor_x_m: void=0.0, reference=-9.0\n" + table(t, z, z, header="time_s,void_mm,ref_mm")
    msg = refusal(write(tmp_path, text))
    assert "rec.csv" in msg and "header line 1" in msg
    assert "'reference'" in msg and "void, ref" in msg


@pytest.mark.parametrize("header, column, found", [
    ("time_s,deflection", "column 2 'deflection'", "no length unit"),
    ("time_s,deflection [V]", "column 2 'deflection [V]'", "unit 'V'"),
    ("time_s,void_zone", "column 2 'void_zone'", "no length unit"),
])
def test_deflection_column_without_length_unit_refused(tmp_path, header, column, found):
    msg = refusal(write(tmp_path, "# rail: left\n" + header + "\n0.0,1.0\n0.1,2.0\n"))
    assert "rec.csv" in msg and "line 2" in msg and column in msg and found in msg
    assert "mm, um, µm or m" in msg


@pytest.mark.parametrize("header", ["time,deflection_mm", "Zeit;Weg_mm", "t [V],deflection_mm"])
def test_time_column_without_time_unit_refused(tmp_path, header):
    sep = ";" if ";" in header else ","
    msg = refusal(write(tmp_path, f"{header}\n0{sep}1\n1{sep}2\n"))
    assert "rec.csv" in msg and "line 1, column 1" in msg and "expected a time unit" in msg


def test_no_time_column_refused(tmp_path):
    msg = refusal(write(tmp_path, "deflection_mm,ref_mm\n0.1,0.2\n0.2,0.3\n"))
    assert "rec.csv" in msg and "line 1" in msg and "no time column" in msg
    assert "'time_s'" in msg


# --- validation ----------------------------------------------------------------------------

def test_empty_file_refused(tmp_path):
    msg = refusal(write(tmp_path, ""))
    assert "rec.csv" in msg and "empty" in msg and "expected a header row" in msg


def test_header_without_data_refused(tmp_path):
    msg = refusal(write(tmp_path, "# trackid record 1\n# rail: left\ntime_s,deflection_mm\n\n"))
    assert "rec.csv" in msg and "line 3" in msg and "no data rows" in msg
    assert "expected at least two rows" in msg


def test_only_metadata_refused(tmp_path):
    msg = refusal(write(tmp_path, "# trackid record 1\n# rail: left\n"))
    assert "rec.csv" in msg and "line 2" in msg and "expected a header row" in msg


def test_non_numeric_cell_refused_with_line_column_and_text(tmp_path):
    t, z = basin(n=30)
    lines = table(t, z).splitlines()
    lines[17] = lines[17].split(",")[0] + ",0.12x4"     # file line 1 + 17 after the '#' line
    msg = refusal(write(tmp_path, "# rail: left\n" + "\n".join(lines) + "\n"))
    assert "rec.csv" in msg and "line 19" in msg and "column 'deflection_mm'" in msg
    assert "'0.12x4'" in msg and "expected a number" in msg


def test_non_numeric_cell_in_decimal_comma_file(tmp_path):
    path = write(tmp_path, "Zeit [s];Weg [mm]\n0,000000;0,1\n0,000417;0.2\n0,000833;0,3\n")
    msg = refusal(path)
    assert "line 3, column 'Weg [mm]'" in msg and "'0.2'" in msg and "decimal comma" in msg


def test_short_row_refused(tmp_path):
    msg = refusal(write(tmp_path, "time_s,void_mm,ref_mm\n0.0,1,2\n0.1,1\n0.2,1,2\n"))
    assert "rec.csv" in msg and "line 3" in msg and "found 2 fields; expected 3" in msg


def test_infinite_value_refused(tmp_path):
    msg = refusal(write(tmp_path, "time_s,deflection_mm\n0.0,1\n0.1,inf\n0.2,1\n"))
    assert "line 3, column 'deflection_mm'" in msg and "'inf'" in msg and "finite" in msg


def test_single_row_refused(tmp_path):
    msg = refusal(write(tmp_path, "time_s,deflection_mm\n0.0,1\n"))
    assert "rec.csv" in msg and "line 2" in msg and "at least two" in msg


def test_missing_time_stamp_refused(tmp_path):
    msg = refusal(write(tmp_path, "time_s,deflection_mm\n0.0,1\n,1\n0.2,1\n"))
    assert "line 3, column 'time_s'" in msg and "empty cell" in msg and "time stamp" in msg


def test_duplicated_time_stamp_refused(tmp_path):
    t, z = basin(n=40)
    t[21] = t[20]
    msg = refusal(write(tmp_path, "# trackid record 1\n" + table(t, z)))
    # data row k is file line k + 3 (version line, header row)
    assert "rec.csv" in msg and "line 24, column 'time_s'" in msg
    assert "repeats line 23" in msg and "expected strictly increasing time stamps" in msg


def test_non_monotonic_time_refused_listing_lines(tmp_path):
    t, z = basin(n=40)
    t[10], t[11] = t[11], t[10]
    t[30], t[31] = t[31], t[30]
    msg = refusal(write(tmp_path, table(t, z)))
    assert "rec.csv" in msg and "line 13, column 'time_s'" in msg and "is earlier than" in msg
    assert "2 duplicated or decreasing" in msg and "line(s) 13, 33" in msg
    assert "expected strictly increasing" in msg


def test_sampling_rate_contradicting_header_refused(tmp_path):
    t, z = basin(fs=2000.0)
    msg = refusal(write(tmp_path, "# sampling_rate_hz: 2400\n" + table(t, z)))
    assert "rec.csv" in msg and "header line 1" in msg
    assert "2400 Hz" in msg and "2000 Hz" in msg and "16.7 % off" in msg
    assert "time column 'time_s'" in msg and "expected the two to agree within 1 %" in msg


def test_sampling_rate_within_one_percent_accepted(tmp_path):
    t, z = basin(fs=2410.0)
    assert read_record(write(tmp_path, "# sampling_rate_hz: 2400\n" + table(t, z))) \
        .sampling_rate_hz == 2400.0


def test_sampling_rate_taken_from_time_column_when_not_given(tmp_path):
    t, z = basin()
    rec = read_record(write(tmp_path, table(t, z)))
    assert rec.sampling_rate_hz == pytest.approx(FS, rel=1e-4)
    assert any("taken from the time column" in n for n in rec.notes)


def test_nan_cells_masked_at_exact_indices(tmp_path):
    t, z = basin(n=60)
    text = table(t, z).splitlines()
    for k, cell in ((5, ""), (6, "nan"), (7, "NaN"), (40, "")):
        text[k + 1] = text[k + 1].split(",")[0] + "," + cell
    rec = read_record(write(tmp_path, "\n".join(text) + "\n"))
    z_read = rec.channels["deflection"]
    np.testing.assert_array_equal(np.flatnonzero(~rec.valid["deflection"]), [5, 6, 7, 40])
    np.testing.assert_array_equal(np.flatnonzero(np.isnan(z_read)), [5, 6, 7, 40])
    assert rec.time.size == 60
    note = next(n for n in rec.notes if "missing sample" in n)
    assert "read 4 missing sample(s)" in note and f"{t[5]:.6f}-{t[7]:.6f} s" in note


def test_gap_filled_with_invalid_samples_at_exact_indices(tmp_path):
    t, z = basin(n=100)
    keep = np.r_[0:30, 34:100]                    # samples 30-33 lost: a 5-step time step
    rec = read_record(write(tmp_path, "# sampling_rate_hz: 2400\n" + table(t[keep], z[keep])))
    assert rec.time.size == 100
    np.testing.assert_array_equal(np.flatnonzero(~rec.valid["deflection"]), [30, 31, 32, 33])
    np.testing.assert_allclose(rec.time, np.round(t, 6), atol=2e-6)
    np.testing.assert_allclose(rec.time[keep], np.round(t[keep], 6), rtol=0, atol=0)
    assert np.all(np.diff(rec.time) > 0)
    note = next(n for n in rec.notes if "gap" in n)
    assert "1 gap(s)" in note and "4 missing samples" in note
    assert f"{t[29]:.6f}-{t[34]:.6f} s" in note


def test_clipped_sensor_flagged_and_masked_values_kept(tmp_path):
    t, z = basin(n=200, depth_mm=3.0)
    clipped = np.minimum(z, 2.5)                  # flat top at the range limit
    at_limit = np.flatnonzero(clipped == 2.5)
    assert at_limit.size >= 5
    rec = read_record(write(tmp_path, "# sampling_rate_hz: 2400\n" + table(t, clipped)))
    np.testing.assert_array_equal(np.flatnonzero(~rec.valid["deflection"]), at_limit)
    np.testing.assert_allclose(rec.channels["deflection"], np.round(clipped, 6) * 1e-3,
                               rtol=1e-12)
    note = next(n for n in rec.notes if "clipped" in n)
    assert "2.500000 mm" in note and f"{at_limit.size} samples" in note
    assert f"{t[at_limit[0]]:.6f}-{t[at_limit[-1]]:.6f} s" in note


def test_clipped_minimum_with_quantised_data(tmp_path):
    # a 1 um ADC step: the floor of -0.050 mm is held for 6 samples
    t = np.arange(100) / FS
    z_um = np.round(400 * np.sin(2 * np.pi * 12 * t)).astype(float)
    z_um[60:66] = -450.0
    z_um = np.maximum(z_um, -450.0)
    rec = read_record(write(tmp_path, table(t, z_um, header="time_s,z_um")))
    np.testing.assert_array_equal(np.flatnonzero(~rec.valid["z"]), np.flatnonzero(z_um == -450))
    assert any("clipped" in n and "minimum" in n for n in rec.notes)


def test_flat_resting_line_at_an_extreme_is_not_clipping(tmp_path):
    # noise-free: zero before and after the basin, and zero is the minimum
    t = np.arange(300) / FS
    z = np.where(np.abs(t - t[150]) < 0.02, 0.6 * np.cos((t - t[150]) / 0.02 * np.pi / 2), 0.0)
    rec = read_record(write(tmp_path, table(t, z)))
    assert rec.valid["deflection"].all()
    assert not any("clipped" in n for n in rec.notes)


def test_smooth_extremum_on_a_coarse_adc_grid_is_not_clipping(tmp_path):
    # noise-free, 1 um steps: the top code is held for many samples, as is the one below it
    t = np.arange(2000) / FS
    z_um = np.round(300 * np.sin(2 * np.pi * 0.5 * t))
    top = np.flatnonzero(z_um == z_um.max())
    assert top.size >= 5 and np.all(np.diff(top) == 1)
    rec = read_record(write(tmp_path, table(t, z_um, header="time_s,z_um")))
    assert rec.valid["z"].all()
    assert not any("clipped" in n for n in rec.notes)


def test_peak_reached_in_a_short_run_is_not_clipping(tmp_path):
    t, z = basin()
    z[99:103] = z.max()                            # four equal samples: below the run length
    rec = read_record(write(tmp_path, table(t, z)))
    assert rec.valid["deflection"].all()
    assert not any("clipped" in n for n in rec.notes)


# --- coverage around axles -----------------------------------------------------------------

def coverage_record(tmp_path):
    t, z = basin(n=1000)
    keep = np.r_[0:200, 260:1000]                  # 60 samples lost at 0.0833-0.1083 s
    text = "# sampling_rate_hz: 2400\n" + table(t[keep], z[keep])
    lines = text.splitlines()
    for k in range(600, 610):                      # 10 NaN samples, record index k
        row = np.searchsorted(keep, k) + 2
        lines[row] = lines[row].split(",")[0] + ","
    return read_record(write(tmp_path, "\n".join(lines) + "\n"))


def test_missing_near_counts_gaps_nans_and_record_ends(tmp_path):
    rec = coverage_record(tmp_path)
    hw = 50.5 / FS                                 # 101 samples, clear of rounding
    t_gap, t_nan, t_clean = rec.time[230], rec.time[605], rec.time[400]
    result = missing_near(rec, None, [t_gap, t_nan, t_clean, rec.time[0], 10.0], hw)
    times = [r[0] for r in result]
    fractions = np.array([r[1] for r in result])
    assert times[0] == t_gap
    assert fractions[0] == pytest.approx(60 / 101, abs=1e-9)
    assert fractions[1] == pytest.approx(10 / 101, abs=1e-9)
    assert fractions[2] == 0.0
    assert fractions[3] == pytest.approx(0.5, abs=0.01)     # half the window before the start
    assert fractions[4] == 1.0


def test_check_coverage_flags_gappy_axles_and_refuses_only_when_none_is_covered(tmp_path):
    rec = coverage_record(tmp_path)
    hw = 50.5 / FS
    coverage, short = check_coverage(rec, "deflection", [rec.time[400], rec.time[605]], hw)
    assert [f for _, f in coverage][0] == 0.0 and short == []
    coverage, short = check_coverage(rec, "deflection_mm", [rec.time[400], rec.time[230]], hw)
    assert short == [1] and coverage[1][1] == pytest.approx(60 / 101, abs=1e-9)
    with pytest.raises(RecordError) as info:
        check_coverage(rec, "deflection_mm", [rec.time[230], rec.time[0]], hw, max_missing=0.2)
    msg = str(info.value)
    assert "rec.csv" in msg and "'deflection'" in msg and "every axle time" in msg
    assert f"{rec.time[230]:.6f} s (59 % missing)" in msg
    assert "expected at most 20 % missing near at least one axle" in msg


def test_check_coverage_sees_clipped_samples_as_missing(tmp_path):
    t, z = basin(n=400, depth_mm=3.0)
    rec = read_record(write(tmp_path, table(t, np.minimum(z, 1.0))))
    n_clipped = int((~rec.valid["deflection"]).sum())
    assert n_clipped > 0.2 * 21
    with pytest.raises(RecordError, match=r"at most 20 % missing"):
        check_coverage(rec, None, [t[200]], 10 / FS)
