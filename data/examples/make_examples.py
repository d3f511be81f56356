"""Regenerate the example records in this folder: ``python data/examples/make_examples.py``.

The paper's case 2 (seeds/000 Sections 2 and 4): an SBB RBDe 560 Domino at
125 km/h over a reference zone and a voided zone, simulated with the one-beam
model of Eq. (1)-(6) (trackid.dynamics): Table 1's track mass and damping, the
foundation modulus set so that the rail-level stiffness is the paper's 153 kN/mm
(reference) and 136 kN/mm (voided zone), and in the voided zone a void of
3.06 mm over 2.75 m (the paper identifies 3.06 mm and estimates 2.5-3.0 m)
centred on the sensor. Wheel loads are the catalogue's nominal loads with a
+-8 % spread per axle. LVDT-like noise: 10 um white, 3 um mains hum at 50 Hz,
1 um quantisation.

Written: ``domino_reference.csv``, ``domino_voided.csv`` (one channel each) and
``domino_two_sensors.csv`` (both zones measured synchronously, 9 m apart, as in
the paper's set-up), each with its generating truth in ``<name>.truth.json``.
"""
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from trackid import elastic
from trackid.dynamics import BilinearFoundation, OneBeamTrack, simulate_passage, void_zone
from trackid.io import write_record
from trackid.params import TRACK_PARAMETERS
from trackid.synth import record_with_lvdt_noise
from trackid.trains import load_train

HERE = Path(__file__).resolve().parent
SPEED_M_S = 125 / 3.6
NOISE = {"white_um": 10.0, "hum_um": 3.0, "hum_hz": 50.0, "quantum_um": 1.0}
VOID = {"start_m": -1.375, "end_m": 1.375, "depth_m": 3.06e-3}


def modulus_for(stiffness_N_per_m, ei):
    """Foundation modulus [N/m^2] that gives rail-level stiffness 8 EI / L^3."""
    L = (8 * ei / stiffness_N_per_m) ** (1 / 3)
    return float(elastic.foundation_modulus(ei, L))


def track(stiffness_kN_mm, void):
    p = dict(TRACK_PARAMETERS["paper-table1"], foundation_modulus=modulus_for(
        stiffness_kN_mm * 1e6, TRACK_PARAMETERS["paper-table1"]["ei"]))
    return OneBeamTrack.from_parameters(p, void_depth=void_zone(**void) if void else None), p


def write(name, sim, names, zones, rng):
    meta = {"site": "Example line km 12.345", "rail": "left",
            "generator": "trackid.dynamics.simulate_passage (one-beam model, Eq. 1-6)"}
    rec = sim.to_record(names=names, metadata=meta)
    rec = record_with_lvdt_noise(rec, rng=rng, white_m=NOISE["white_um"] * 1e-6,
                                 hum_m=NOISE["hum_um"] * 1e-6, quantum_m=NOISE["quantum_um"] * 1e-6)
    if len(names) == 1:
        rec = replace(rec, sensor_x_m={})
    write_record(HERE / f"{name}.csv", rec)
    truth = {"train": sim.inputs["train"], "speed_m_s": SPEED_M_S, "acceleration_m_s2": 0.0,
             "direction": "forward", "wheel_load_kN": [round(f * 1e-3, 4) for f in
                                                       sim.inputs["wheel_loads_N"]],
             "channels": zones, "noise": NOISE, "generator": meta["generator"],
             "dt_s": sim.inputs["dt_s"], "dx_m": sim.inputs["dx_m"]}
    (HERE / f"{name}.truth.json").write_text(json.dumps(truth, indent=2) + "\n")


def zone_truth(p, void, x_m):
    L = float(elastic.characteristic_length(p["ei"], p["foundation_modulus"]))
    return {"sensor_x_m": x_m, "L_m": L,
            "stiffness_kN_per_mm": float(elastic.rail_stiffness(p["ei"], L)) * 1e-6,
            "foundation_modulus_MN_per_m2": p["foundation_modulus"] * 1e-6,
            "foundation_damping_MN_s_per_m2": p["foundation_damping"] * 1e-6,
            "mass_per_length_kg_per_m": p["mass_per_length"], "ei_MN_m2": p["ei"] * 1e-6,
            "void": None if void is None else {
                "start_m": void["start_m"] + x_m, "end_m": void["end_m"] + x_m,
                "depth_mm": void["depth_m"] * 1e3}}


def main():
    train = load_train("RBDe560")
    rng = np.random.default_rng(2024)
    wheel = train.nominal_wheel_loads_N * rng.uniform(0.92, 1.08, train.n_axles)
    common = dict(speed_m_s=SPEED_M_S, wheel_loads_N=wheel, sampling_rate_hz=2400.0)
    ref_track, p_ref = track(153.0, None)
    void_track, p_void = track(136.0, VOID)
    sim = simulate_passage(ref_track, train, sensor_x_m=(0.0,), **common)
    write("domino_reference", sim, ["deflection"], {"deflection": zone_truth(p_ref, None, 0.0)}, rng)
    sim = simulate_passage(void_track, train, sensor_x_m=(0.0,), **common)
    write("domino_voided", sim, ["deflection"], {"deflection": zone_truth(p_void, VOID, 0.0)}, rng)
    # both zones on one track: reference foundation 9 m before the voided zone
    k_ref, k_void = p_ref["foundation_modulus"], p_void["foundation_modulus"]
    modulus = lambda x: np.where(np.asarray(x) > -4.5, k_void, k_ref)
    both = OneBeamTrack(p_void["ei"], p_void["mass_per_length"], BilinearFoundation(
        modulus, p_void["foundation_damping"], void_zone(**VOID)))
    sim = simulate_passage(both, train, sensor_x_m=(-9.0, 0.0), **common)
    write("domino_two_sensors", sim, ["ref", "void"],
          {"ref": zone_truth(p_ref, None, -9.0), "void": zone_truth(p_void, VOID, 0.0)}, rng)


if __name__ == "__main__":
    main()
