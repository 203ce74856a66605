#!/usr/bin/env python3
"""Reference scan angles of a Lighthouse v2 base station, independent of the crate.

Writes tests/data/lighthouse_v2_vectors.json, read by tests/lighthouse.rs.

Sources (the crate's docs name the same):
  * ideal sweeps: cflib (the Crazyflie Python client, `pip install cflib`),
    `cflib.localization.lighthouse_bs_vector.LighthouseBsVector.from_cart(p)`,
    properties `lh_v2_angle_1` / `lh_v2_angle_2`;
  * calibration terms: the Crazyflie firmware's published LH2 forward model,
    `lighthouseCalibrationMeasurementModelLh2` (src/utils/src/lighthouse/
    lighthouse_calibration.c), written out below in double precision:

        a = atan2(y, x),  r = sqrt(x^2 + y^2)
        theta = a + asin(z * tan(t - tilt) / r) - (phase - gibmag * cos(a + gibphase))

    with t = -30 deg for the first sweep and +30 deg for the second; the firmware
    leaves curve and ogee unused.

Angle conventions (checked by the asserts below):
  * cflib returns angles in (-pi, pi]; the crate reports them mod 2*pi in [0, 2*pi).
    Every angle below is written mod 2*pi.
  * cflib computes q = tan(atan2(z, x)) / sqrt(1 + tan(atan2(y, x))^2), which is z/r for
    x > 0 and -z/r for x < 0: in front of the station (x > 0) cflib and the firmware
    formula agree, behind it (x < 0) cflib's asin term changes sign. Points behind lie
    outside the station's field of view (the crate refuses them); the script checks the
    sign flip on one such point and records it as a refused case.

Run:  python3 scripts/lighthouse_reference.py   (from the repository root)
"""

import importlib.metadata
import json
import math
import sys
from pathlib import Path

import numpy as np

from cflib.localization.lighthouse_bs_vector import LighthouseBsVector

TAU = 2.0 * math.pi
T = [-math.pi / 6.0, math.pi / 6.0]
SEED = 20261215
HALF_AZ = math.radians(75.0)  # field of view the crate states (150 x 110 deg)
HALF_EL = math.radians(55.0)


def wrap(theta):
    t = math.fmod(theta, TAU)
    if t < 0.0:
        t += TAU
    if t >= TAU:
        t = 0.0
    return t


def firmware_lh2(p, m, s):
    """lighthouseCalibrationMeasurementModelLh2 in double precision (no clipping)."""
    x, y, z = p
    a = math.atan2(y, x)
    r = math.sqrt(x * x + y * y)
    base = a + math.asin(z * math.tan(T[m] - s["tilt"]) / r)
    comp_gib = -s["gibmag"] * math.cos(a + s["gibphase"])
    return base - (s["phase"] + comp_gib)


def cflib_ideal(p):
    v = LighthouseBsVector.from_cart(list(p))
    return [v.lh_v2_angle_1, v.lh_v2_angle_2]


def sweep(tilt=0.0, phase=0.0, gibphase=0.0, gibmag=0.0):
    return {"tilt": tilt, "phase": phase, "gibphase": gibphase, "gibmag": gibmag,
            "curve": 0.0, "ogeephase": 0.0, "ogeemag": 0.0}


def points(rng, n):
    """Points inside the field of view: azimuth within 70 deg, elevation within 50 deg,
    0.3 to 8 m away."""
    out = []
    for _ in range(n):
        az = rng.uniform(-math.radians(70), math.radians(70))
        el = rng.uniform(-math.radians(50), math.radians(50))
        d = rng.uniform(0.3, 8.0)
        out.append([d * math.cos(el) * math.cos(az), d * math.cos(el) * math.sin(az),
                    d * math.sin(el)])
    return out


def main():
    rng = np.random.default_rng(SEED)
    pts = points(rng, 40)
    # A few special points: straight ahead, on the horizon, near the field's corners.
    pts += [[2.0, 0.0, 0.0], [1.0, 0.0, 0.5], [1.0, -0.3, -0.2], [3.0, 3.0 * math.tan(math.radians(74)), 0.1],
            [1.0, 0.0, math.tan(math.radians(54))]]

    stations = []
    ideal = {"name": "ideal", "source": "cflib LighthouseBsVector.from_cart (ideal sweeps)",
             "sweeps": [sweep(), sweep()], "cases": []}
    for p in pts:
        ang = cflib_ideal(p)
        for m in range(2):
            # cflib and the firmware formula agree in front of the station.
            assert abs(ang[m] - firmware_lh2(p, m, ideal["sweeps"][m])) < 1e-13, (p, m)
        ideal["cases"].append({"point": p, "angles": [wrap(a) for a in ang]})
    stations.append(ideal)

    calibrated = [
        ("phase-tilt", [sweep(tilt=-0.0047, phase=0.0123), sweep(tilt=0.0061, phase=-0.0089)]),
        ("gibbous", [sweep(gibphase=1.234, gibmag=0.0042), sweep(gibphase=-2.1, gibmag=-0.0035)]),
        ("full", [sweep(tilt=0.0032, phase=-0.0211, gibphase=0.51, gibmag=0.0027),
                  sweep(tilt=-0.0044, phase=0.0175, gibphase=2.93, gibmag=-0.0019)]),
        ("large", [sweep(tilt=0.05, phase=0.3, gibphase=-0.7, gibmag=0.02),
                   sweep(tilt=-0.04, phase=-0.25, gibphase=1.9, gibmag=0.015)]),
    ]
    for name, sw in calibrated:
        st = {"name": name,
              "source": "Crazyflie firmware lighthouseCalibrationMeasurementModelLh2",
              "sweeps": sw, "cases": []}
        for p in pts:
            st["cases"].append({"point": p,
                                "angles": [wrap(firmware_lh2(p, m, sw[m])) for m in range(2)]})
        stations.append(st)

    # Points the crate must refuse (with the ideal station and the stated field of view).
    behind = [-2.0, 0.3, 0.4]
    fw = firmware_lh2(behind, 0, sweep())
    cf = cflib_ideal(behind)[0]
    # Behind the station cflib's asin term flips sign: the two disagree.
    assert abs(wrap(fw) - wrap(cf)) > 1e-3, "expected cflib's sign flip behind the station"
    refused = [
        {"point": behind, "error": "outside_field_of_view",
         "note": "behind the station; cflib %.12f vs firmware formula %.12f" % (wrap(cf), wrap(fw))},
        {"point": [1.0, math.tan(math.radians(80)), 0.0], "error": "outside_field_of_view",
         "note": "azimuth 80 deg > 75 deg"},
        {"point": [1.0, 0.0, math.tan(math.radians(60))], "error": "outside_field_of_view",
         "note": "elevation 60 deg > 55 deg"},
        {"point": [0.0, 0.0, 1.0], "error": "on_rotor_axis", "note": "r = 0"},
    ]

    out = {
        "generator": "scripts/lighthouse_reference.py",
        "cflib_version": importlib.metadata.version("cflib"),
        "numpy_version": np.__version__,
        "python_version": sys.version.split()[0],
        "seed": SEED,
        "sweep_plane_tilts": T,
        "field_of_view": {"half_azimuth": HALF_AZ, "half_elevation": HALF_EL},
        "angle_range": "[0, 2*pi): cflib's (-pi, pi] angles and the firmware's values mod 2*pi",
        "stations": stations,
        "refused": refused,
    }
    path = Path(__file__).resolve().parent.parent / "tests" / "data" / "lighthouse_v2_vectors.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print("wrote", path, sum(len(s["cases"]) for s in stations), "cases")


if __name__ == "__main__":
    main()
