"""Planned versus random board poses on the simulator (issue 12 section 3).

Per seed (VLP-16, pinhole, 2 cm range noise): 12 random board poses of the simulator; the
first 3 are calibrated, :func:`lidarcam.calibration.plan_next_poses` proposes the next
``--n-planned`` poses from them (one plan, greedy order), each proposed pose is simulated
(``dataclasses.replace(sim, poses_T_cam_board=...)``, its own noise streams) and the
calibration is repeated with 3 random + the first m planned (m = 1 .. n), against 3 .. 12
random. The start is what a user gets: the first 3 random captures with the board found on
both sides; when the tool refuses to calibrate them (a wrong object taken for the board,
which the others contradict), one is retaken (the next random capture in its place).
Every calibration is the library's (image and LiDAR sides on the rendered image and
swept cloud, the guided second pass, the joint solve). Logs, per planned capture, how many
boards the solve used and the translation std the plan predicted against the fit's. Writes
``OUT/bench_plan.json``, ``OUT/bench_plan.png`` (error against the number of captures) and
prints a markdown table and, at 6 captures, median, worst and seeds within 1 cm / 0.2 deg.

    nice -n 15 .venv/bin/python scripts/bench_plan.py --seeds 0 1 2 3 4 --out /tmp/bench_plan
    # the cheap run of the 6-capture numbers only:
    nice -n 15 .venv/bin/python scripts/bench_plan.py --seeds 0 1 2 3 4 --n-planned 3 \
        --random-counts 3 6 --out /tmp/bench_plan6
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np


def calibrate_outcomes(outcomes, camera, board, settings):
    """Library solve on copies of ``outcomes`` (the second LiDAR pass changes them)."""
    from lidarcam.calibration import solve_outcomes
    from lidarcam.errors import CalibrationError

    try:
        result, good = solve_outcomes(copy.deepcopy(outcomes), camera, board, settings)
    except CalibrationError as exc:
        return None, None, str(exc)
    return result, good, None


def run_seed(
    seed: int,
    n_random: int,
    n_planned: int,
    noise_m: float,
    log,
    plan_overrides=None,
    random_counts=None,
) -> dict:
    from lidarcam.calibration import (
        CalibrationSettings,
        PlanSettings,
        plan_next_poses,
        process_arrays,
        scan_pattern,
    )
    from lidarcam.calibration.plan_features import canonical_from_plan
    from lidarcam.datasets.sim import SimSettings, Simulation
    from lidarcam.geometry import transform_difference

    t0, c0 = time.perf_counter(), time.process_time()
    sim = Simulation.prepare(
        SimSettings(
            lidar="vlp16", camera="pinhole", n_poses=n_random, seed=seed, range_noise_m=noise_m
        )
    )
    st = CalibrationSettings(figures=False, overlays=False, leave_one_out=False, jobs=1)

    def outcome(s, i):
        cap = s.capture(i)
        return process_arrays(cap.name, cap.image, cap.cloud, s.camera, s.board, st)

    rand = [outcome(sim, i) for i in range(n_random)]

    def error(outcomes):
        res, good, why = calibrate_outcomes(outcomes, sim.camera, sim.board, st)
        if res is None:
            return None, None, why
        dt, dr = transform_difference(res.T_cam_lidar, sim.T_cam_lidar)
        return (float(dt), float(dr)), (res, good), None

    def used_and_predicted(fit, n):
        """(captures used of n, the failed ones' reasons, predicted std after the fit)."""
        from lidarcam.calibration.predicted import estimate_noise, predict_std

        res, good = fit
        feats = [good[i].features for i in res.used]
        noise = estimate_noise(feats, res.T_cam_lidar, sim.camera, sim.board, None, res.sigmas)
        p = predict_std(feats, res.T_cam_lidar, sim.camera, sim.board, None, noise)
        return len(res.used), n, [float(v) for v in p.translation_m]

    curve_random = {}
    for n in random_counts or range(3, n_random + 1):
        e, _, why = error(rand[:n])
        curve_random[n] = e
        log.info("seed %d random %d: %s", seed, n, e or why)
    start, e3, fit3, why = first_start(rand, error)
    if fit3 is None:  # no 3 of the random captures calibrate: not counted
        log.warning("seed %d: no 3 random captures calibrate (%s)", seed, why)
        return {"seed": seed, "random": curve_random, "start_failed": why}
    if start != [0, 1, 2]:
        log.info("seed %d: start from random captures %s (%s)", seed, start, why)
    res3, good3 = fit3
    rand_start = [rand[i] for i in start]
    feats = [good3[i].features for i in res3.used]
    tp, cp = time.perf_counter(), time.process_time()
    plan = plan_next_poses(
        feats,
        res3.T_cam_lidar,
        sim.camera,
        sim.board,
        scan_pattern([o.cloud for o in rand_start]),
        PlanSettings(n_poses=n_planned, **(plan_overrides or {})),
        None,
        res3.sigmas,
    )
    plan_s, plan_cpu = time.perf_counter() - tp, time.process_time() - cp
    planned_T = [canonical_from_plan(p.T_cam_board, sim.board) for p in plan.poses]
    sim2 = replace(sim, poses_T_cam_board=list(sim.poses_T_cam_board) + planned_T)
    planned = [outcome(sim2, n_random + k) for k in range(len(planned_T))]
    curve_planned, detail = {3: e3}, {}
    for m in range(1, len(planned) + 1):
        e, fit, why = error(rand_start + planned[:m])
        curve_planned[3 + m] = e
        log.info("seed %d planned 3+%d: %s", seed, m, e or why)
        if fit is not None:  # used boards, and the plan's predicted std against the fit's
            used, n, pred_t = used_and_predicted(fit, 3 + m)
            plan_t = plan.poses[m - 1].predicted_std_after["translation_m"]
            detail[3 + m] = {"used": used, "of": n, "fit_std_t": pred_t, "plan_std_t": plan_t}
            log.info(
                "seed %d 3+%d: %d of %d boards used; translation std (cm) the plan predicted "
                "%s, the fit predicts %s; pose %s",
                seed, m, used, n, [round(v * 100, 2) for v in plan_t],
                [round(v * 100, 2) for v in pred_t], plan.poses[m - 1].hint,
            )  # fmt: skip
    return {
        "seed": seed,
        "random": curve_random,
        "start": start,
        "planned": curve_planned,
        "planned_failed": [o.id for o in planned if o.features is None],
        "planned_detail": detail,
        "plan": plan.to_dict(),
        "plan_s": plan_s,
        "plan_cpu_s": plan_cpu,
        "seconds": time.perf_counter() - t0,
        "cpu_s": time.process_time() - c0,
    }


def first_start(rand, error):
    """The 3 random captures the planned run starts from, as a user gets them: the first 3
    whose board both sides found, and when the tool refuses to calibrate those (a wrong object
    taken for the board contradicts the others), one of them retaken: the next capture in its
    place, trying each place (fewest captures taken first). Returns (indices, error, fit,
    why the earlier starts failed or None)."""
    import itertools

    usable = [i for i, o in enumerate(rand) if o.features is not None][:8]
    refused = []
    for combo in sorted(itertools.combinations(usable, 3), key=lambda c: (max(c), c)):
        e, fit, why = error([rand[i] for i in combo])
        if fit is not None:
            skipped = sorted(set(range(max(combo))) - set(usable))
            notes = [f"captures {skipped}: no board found"] if skipped else []
            return list(combo), e, fit, "; ".join(notes + refused) or None
        refused.append(f"{list(combo)}: {why}")
    return None, None, None, "; ".join(refused) or "fewer than 3 captures with a board"


def summary_table(runs: list[dict]) -> str:
    """Markdown: per number of captures, median and max error (cm, deg) over the seeds."""
    ns = sorted(
        {int(n) for r in runs for n in r["random"]} | {int(n) for r in runs for n in r["planned"]}
    )
    rows = [
        "| captures | random: median / max translation (cm) | random: median / max rotation (deg) "
        "| planned (3 random + planned): median / max translation (cm) | planned: median / max "
        "rotation (deg) |",
        "|---|---|---|---|---|",
    ]

    def stats(kind, n):
        vals = [r[kind].get(n) or r[kind].get(str(n)) for r in runs]
        if any(v is None for v in vals):
            ok = [v for v in vals if v is not None]
            miss = len(vals) - len(ok)
        else:
            ok, miss = vals, 0
        if not ok:
            return "-", "-"
        t = np.array([v[0] for v in ok]) * 100
        d = np.array([v[1] for v in ok])
        tail = f" ({miss} failed)" if miss else ""
        return (
            f"{np.median(t):.2f} / {t.max():.2f}{tail}",
            f"{np.median(d):.3f} / {d.max():.3f}",
        )

    for n in ns:
        rt, rr = stats("random", n)
        pt, pr = stats("planned", n)
        rows.append(f"| {n} | {rt} | {rr} | {pt} | {pr} |")
    return "\n".join(rows)


def target_lines(runs: list[dict], n: int = 6, t_m: float = 0.01, r_deg: float = 0.2) -> str:
    """Per kind at ``n`` captures: median, worst and how many seeds are within the target."""
    lines = []
    for kind in ("random", "planned"):
        vals = [r[kind].get(n) or r[kind].get(str(n)) for r in runs]
        ok = np.array([v for v in vals if v is not None]).reshape(-1, 2)
        if not len(ok):
            continue
        within = int(((ok[:, 0] <= t_m) & (ok[:, 1] <= r_deg)).sum())
        lines.append(
            f"{kind} at {n} captures: median {np.median(ok[:, 0]) * 100:.2f} cm / "
            f"{np.median(ok[:, 1]):.3f} deg, worst {ok[:, 0].max() * 100:.2f} cm / "
            f"{ok[:, 1].max():.3f} deg; {within} of {len(vals)} seeds within "
            f"{t_m * 100:g} cm and {r_deg:g} deg ({len(vals) - len(ok)} failed)"
        )
    return "\n".join(lines)


def curve_figure(runs: list[dict], path: Path) -> None:
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for kind, colour in (("random", "tab:grey"), ("planned", "tab:red")):
        ns = sorted({int(n) for r in runs for n in r[kind]})
        for j, (ax, scale) in enumerate(zip(axes, (100.0, 1.0))):
            for r in runs:
                pts = [(n, r[kind][n][j] * scale) for n in ns if r[kind].get(n)]
                if pts:
                    ax.plot(*zip(*pts), color=colour, alpha=0.3, lw=1)
            med = [
                (n, np.median([r[kind][n][j] * scale for r in runs if r[kind].get(n)]))
                for n in ns
                if any(r[kind].get(n) for r in runs)
            ]
            ax.plot(*zip(*med), color=colour, lw=2.5, marker="o", label=f"{kind} (median)")
    axes[0].axhline(1.0, color="k", ls=":", lw=1)
    axes[1].axhline(0.2, color="k", ls=":", lw=1)
    axes[0].set_ylabel("translation error (cm)")
    axes[1].set_ylabel("rotation error (deg)")
    for ax in axes:
        ax.set_xlabel("captures (planned: 3 random + planned)")
        ax.set_yscale("log")
        ax.legend()
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"VLP-16, pinhole, 2 cm range noise, {len(runs)} seeds: planned vs random poses")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--n-random", type=int, default=12)
    ap.add_argument("--n-planned", type=int, default=9)
    ap.add_argument("--noise-m", type=float, default=0.02)
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_plan"))
    ap.add_argument(
        "--weight-power",
        type=float,
        default=None,
        help="PlanSettings.weight_power (0: no detection weight; default: the library's)",
    )
    ap.add_argument("--reliable-rings", type=int, default=None, help="PlanSettings.reliable_rings")
    ap.add_argument(
        "--rank-common-estimate",
        action="store_true",
        help="PlanSettings.rank_common_estimate (rank with the estimated common terms)",
    )
    ap.add_argument(
        "--random-counts",
        type=int,
        nargs="+",
        default=None,
        help="only these numbers of random captures (default 3 .. n-random; the cheap run: 3 6)",
    )
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log = logging.getLogger("bench_plan")
    log.setLevel(logging.INFO)
    args.out.mkdir(parents=True, exist_ok=True)
    overrides = {
        k: v
        for k, v in (("weight_power", args.weight_power), ("reliable_rings", args.reliable_rings))
        if v is not None
    }
    if args.rank_common_estimate:
        overrides["rank_common_estimate"] = True
    runs = []
    failed = []
    for seed in args.seeds:
        r = run_seed(
            seed, args.n_random, args.n_planned, args.noise_m, log, overrides, args.random_counts
        )
        if "start_failed" in r:
            failed.append(r)
            print(f"seed {seed}: not counted: 3 random captures: {r['start_failed']}", flush=True)
            continue
        runs.append(r)
        (args.out / "bench_plan.json").write_text(json.dumps(runs + failed, indent=1))
        print(
            f"seed {seed}: 6 random {r['random'].get(6)}, 3+3 planned {r['planned'].get(6)}; "
            f"plan {r['plan_s']:.1f} s wall / {r['plan_cpu_s']:.1f} s CPU; seed "
            f"{r['seconds']:.0f} s wall / {r['cpu_s']:.0f} s CPU",
            flush=True,
        )
    curve_figure(runs, args.out / "bench_plan.png")
    table = summary_table(runs) + "\n\n" + target_lines(runs)
    (args.out / "bench_plan.md").write_text(table + "\n")
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
