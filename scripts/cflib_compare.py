#!/usr/bin/env python3
"""Issue 13's Lighthouse comparison: `wmps orient` against cflib's LighthouseGeometrySolver.

The scenario is the crate's `lighthouse-deck` preset (`wmps simulate --network
lighthouse-deck`): four ideal Lighthouse v2 stations at 2.5 m in the corners of a 4 m room,
a Crazyflie Lighthouse deck (four receivers, cflib's `LhDeck4SensorPositions`) at 50
places. For every seed and sweep-noise level the script

1. writes the network and its truth with `wmps simulate --network lighthouse-deck`;
2. runs `wmps orient NETWORK --out SOLUTION --timing` and takes two times: the whole
   process (start, reading the JSON, the orientation, writing the JSON) and, like for like
   with cflib's, the orientation's own (`--timing`: from the angles in memory to the
   solution, the start, adjustment and covariance; its CPU time per run over repeated
   runs, since the process clock ticks at 10 ms);
3. gives cflib the same scan angles as a new user would: per place and station the four
   receivers' two sweep angles (wrapped to (-pi, pi]) as `LighthouseBsVector.from_lh2`, a
   `LhCfPoseSample` augmented with IPPE, the `LighthouseInitialEstimator`, then
   `LighthouseGeometrySolver.solve` (timed together, from the samples to the solution);
   a station that does not see all four receivers of a place is left out of that sample
   (cflib needs all four), a place left with fewer than two stations is dropped;
4. compares both with the truth in the frame of station T1 (the crate's datum; cflib's
   solution is carried into it through its own estimate of T1): the error of each other
   station's centre (mm) and the angle of its rotation error (arc-seconds); the figure per
   run is the worst station; the summary compares their rms over the seeds (one run of
   either may be the closer by chance: both estimates scatter about the truth).

Usage: python3 scripts/cflib_compare.py [--wmps target/release/wmps] [--seeds 1-5]
       [--places 50] [--sigma default,1e-4]
Needs `pip install cflib` (0.1.34; it brings numpy and scipy) and a built `wmps`
(`cargo build --release`).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

try:
    from cflib.localization.lighthouse_bs_vector import LighthouseBsVector, LighthouseBsVectors
    from cflib.localization.lighthouse_cf_pose_sample import LhCfPoseSample, LhCfPoseSampleWrapper
    from cflib.localization.lighthouse_geometry_solution import LighthouseGeometrySolution
    from cflib.localization.lighthouse_geometry_solver import LighthouseGeometrySolver
    from cflib.localization.lighthouse_initial_estimator import LighthouseInitialEstimator
    from cflib.localization.lighthouse_types import LhDeck4SensorPositions
except ImportError as e:  # pragma: no cover - an environment without cflib
    sys.exit(f"cflib_compare: cflib is needed (pip install cflib==0.1.34): {e}")

ARCSEC = math.pi / 180 / 3600


def seeds_arg(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def wrap(a: float) -> float:
    """An angle of the network file, in [0, 2 pi), to (-pi, pi] (cflib's convention)."""
    return a - 2 * math.pi if a > math.pi else a


def ms(t: tuple[float, float]) -> str:
    return f"{t[1] * 1e3:.1f}/{t[0] * 1e3:.1f}"


def rotation_angle(r: np.ndarray) -> float:
    c = (np.trace(r) - 1) / 2
    return math.acos(max(-1.0, min(1.0, c)))


def errors(est: dict[str, tuple[np.ndarray, np.ndarray]], truth: dict[str, tuple[np.ndarray, np.ndarray]]):
    """Worst centre error (m) and rotation error (rad) over the stations other than T1;
    poses as (R_HT, t_HT) in T1's frame."""
    worst_c, worst_r = 0.0, 0.0
    for tid, (r_t, t_t) in truth.items():
        if tid == "T1":
            continue
        if tid not in est:
            return math.inf, math.inf
        r_e, t_e = est[tid]
        c_e, c_t = -r_e.T @ t_e, -r_t.T @ t_t
        worst_c = max(worst_c, float(np.linalg.norm(c_e - c_t)))
        worst_r = max(worst_r, rotation_angle(r_e @ r_t.T))
    return worst_c, worst_r


def child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_wmps(wmps: str, net: str, out: str):
    """The estimate, the whole process's (wall, CPU) and the orientation's own (wall, CPU)
    per run (`--timing`; the process time includes the repeated runs, so it is measured
    by a second process without `--timing`), and whether the model test passed."""
    p = subprocess.run([wmps, "orient", net, "--out", out, "--timing"], capture_output=True, text=True)
    if p.returncode not in (0, 3):
        raise RuntimeError(f"wmps orient: {p.stderr.strip()}")
    own = None
    for line in p.stderr.splitlines():
        if line.startswith("wmps orient: timing:"):
            f = dict(kv.split("=", 1) for kv in line.split(":", 2)[2].split())
            own = (float(f["wall_s"]), float(f["cpu_s"]))
    if own is None:
        raise RuntimeError("wmps orient --timing: no timing line on stderr")
    t0, c0 = time.perf_counter(), child_cpu()
    p = subprocess.run([wmps, "orient", net, "--out", out], capture_output=True, text=True)
    whole = (time.perf_counter() - t0, child_cpu() - c0)
    if p.returncode not in (0, 3):
        raise RuntimeError(f"wmps orient: {p.stderr.strip()}")
    with open(out) as f:
        sol = json.load(f)
    est = {t["id"]: (np.array(t["rotation"]), np.array(t["translation"])) for t in sol["transmitters"]}
    return est, whole, own, sol["fit"].get("passed", False)


def run_cflib(network: dict):
    ids = [t["id"] for t in network["transmitters"]]
    bs_of = {tid: k for k, tid in enumerate(ids)}
    # The deck's places: points D<place>.<receiver>, in order.
    places: dict[str, dict[int, dict[str, list[float]]]] = {}
    for p in network["points"]:
        place, rec = p["id"].rsplit(".", 1)
        obs = {o["transmitter"]: o["angles"] for o in p["observations"]}
        places.setdefault(place, {})[int(rec) - 1] = obs
    positions = LhDeck4SensorPositions.positions
    t0, c0 = time.perf_counter(), time.process_time()
    samples = []
    dropped = 0
    for place in places.values():
        angles: dict[int, LighthouseBsVectors] = {}
        for tid in ids:
            per = [place.get(r, {}).get(tid) for r in range(4)]
            if any(a is None or len(a) != 2 or a[0] is None or a[1] is None for a in per):
                continue
            angles[bs_of[tid]] = LighthouseBsVectors(
                [LighthouseBsVector.from_lh2(wrap(a[0]), wrap(a[1])) for a in per])
        if len(angles) < 2:
            dropped += 1
            continue
        s = LhCfPoseSample(angles)
        s.augment_with_ippe(positions)
        samples.append(LhCfPoseSampleWrapper(s))
    solution = LighthouseGeometrySolution(samples)
    cleaned = LighthouseInitialEstimator.estimate(samples, solution)
    if not solution.progress_is_ok:
        return None, (time.perf_counter() - t0, time.process_time() - c0), False, dropped
    LighthouseGeometrySolver.solve(cleaned, positions, solution)
    secs = (time.perf_counter() - t0, time.process_time() - c0)
    # cflib's pose of a station: p_W = R p_bs + t. Into T1's frame: p_Tj = R_jᵀ R_1 p_T1 + R_jᵀ (t_1 − t_j).
    poses = {ids[k]: (np.array(p.rot_matrix), np.array(p.translation)) for k, p in solution.bs_poses.items()}
    if "T1" not in poses:
        return None, secs, False, dropped
    r1, t1 = poses["T1"]
    est = {tid: (r.T @ r1, r.T @ (t1 - t)) for tid, (r, t) in poses.items()}
    return est, secs, bool(solution.has_converged), dropped


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--wmps", default=os.path.join("target", "release", "wmps"))
    ap.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1-5"))
    ap.add_argument("--places", type=int, nargs="+", default=[50])
    ap.add_argument("--sigma", default="default,1e-4",
                    help="sweep noise levels (rad), comma separated; 'default' is the model's (0.87 arcsec)")
    args = ap.parse_args()
    sigmas = [None if s == "default" else float(s) for s in args.sigma.split(",")]
    if not os.path.exists(args.wmps):
        sys.exit(f"cflib_compare: {args.wmps}: not found (cargo build --release)")

    print("wmps orient against cflib's LighthouseGeometrySolver (cflib 0.1.34), issue 13's Lighthouse scenario:")
    print("4 stations at 2.5 m in a 4 m room, a 4-receiver deck; errors of the worst station against the truth")
    print("in T1's frame; times CPU (user + system) / wall: wmps 'own' from the angles in memory to the")
    print("solution (`--timing`, per run), 'proc' the whole `wmps orient` process (JSON read and write, start-up);")
    print("cflib from its samples to its solution (IPPE, initial estimate and solver, in-process, imports excluded);")
    print("the speed-up is of the like-for-like CPU times, cflib / wmps own (the wall times of a loaded machine")
    print("measure its other jobs); 'proc x' the same against the whole process\n")
    rot = 'rot (")'
    header = (f"{'sigma (rad)':>11} {'places':>6} {'seed':>4} | {'wmps: centre (mm)':>17} {rot:>8} "
              f"{'own cpu/wall (ms)':>17} {'proc cpu/wall (ms)':>18} {'test':>4} | {'cflib: centre (mm)':>18} "
              f"{rot:>8} {'cpu/wall (ms)':>15} {'conv':>4} | {'speed-up':>8} {'proc x':>6}")
    print(header)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for sigma in sigmas:
            for places in args.places:
                for seed in args.seeds:
                    net, truth_p, sol = (os.path.join(d, n) for n in ("net.json", "truth.json", "sol.json"))
                    cmd = [args.wmps, "simulate", "--network", "lighthouse-deck", "--places", str(places),
                           "--seed", str(seed), "--out", net, "--truth", truth_p]
                    if sigma is not None:
                        cmd += ["--scan-angle-sigma", repr(sigma)]
                    p = subprocess.run(cmd, capture_output=True, text=True)
                    if p.returncode != 0:
                        sys.exit(f"cflib_compare: wmps simulate: {p.stderr.strip()}")
                    with open(net) as f:
                        network = json.load(f)
                    with open(truth_p) as f:
                        truth_j = json.load(f)
                    truth = {t["id"]: (np.array(t["rotation"]), np.array(t["translation"]))
                             for t in truth_j["transmitters"]}
                    w_est, w_proc, w_secs, w_pass = run_wmps(args.wmps, net, sol)
                    c_est, c_secs, c_conv, dropped = run_cflib(network)
                    w_c, w_r = errors(w_est, truth)
                    c_c, c_r = errors(c_est, truth) if c_est is not None else (math.inf, math.inf)
                    s_txt = "default" if sigma is None else f"{sigma:g}"
                    print(f"{s_txt:>11} {places:>6} {seed:>4} | {w_c * 1e3:>17.3f} {w_r / ARCSEC:>8.1f} "
                          f"{ms(w_secs):>17} {ms(w_proc):>18} {'pass' if w_pass else 'FAIL':>4} | {c_c * 1e3:>18.3f} "
                          f"{c_r / ARCSEC:>8.1f} {ms(c_secs):>15} {'yes' if c_conv else 'no':>4} | "
                          f"{c_secs[1] / w_secs[1]:>7.0f}x {c_secs[1] / max(w_proc[1], 1e-9):>5.0f}x"
                          + (f"  ({dropped} places dropped for cflib)" if dropped else ""),
                          flush=True)
                    rows.append((s_txt, places, w_c, w_r, w_secs, c_c, c_r, c_secs, w_proc))
    print("\nsummary per noise level and places: rms over the seeds of the worst station's errors; median times")
    ok = True
    keys = []
    for r in rows:
        if (r[0], r[1]) not in keys:
            keys.append((r[0], r[1]))

    def rms(v):
        return math.sqrt(sum(x * x for x in v) / len(v))

    for key in keys:
        g = [r for r in rows if (r[0], r[1]) == key]
        wc, wr = rms([r[2] for r in g]), rms([r[3] for r in g])
        cc, cr = rms([r[5] for r in g]), rms([r[6] for r in g])
        wt, ct = statistics.median(r[4][1] for r in g), statistics.median(r[7][1] for r in g)
        wp = statistics.median(r[8][1] for r in g)
        better = sum(1 for r in g if r[2] <= r[5])
        better_r = sum(1 for r in g if r[3] <= r[6])
        least = min(r[7][1] / r[4][1] for r in g)
        print(f"  sigma {key[0]}, {key[1]} places, {len(g)} seeds: wmps centre {wc * 1e3:.3f} mm, "
              f"rotation {wr / ARCSEC:.1f}\", {wt * 1e3:.2f} ms CPU own ({wp * 1e3:.1f} ms the process); "
              f"cflib centre {cc * 1e3:.3f} mm, rotation {cr / ARCSEC:.1f}\", {ct * 1e3:.1f} ms CPU; "
              f"wmps closer in {better}/{len(g)} runs (centre), {better_r}/{len(g)} (rotation); "
              f"speed-up median {ct / wt:.0f}x, smallest {least:.0f}x (against the process {ct / wp:.0f}x)")
        ok &= wc <= cc and wr <= cr and least >= 50
    print("\nissue 13's targets (rms errors of wmps at most cflib's, >= 50x faster like for like in every run):",
          "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
