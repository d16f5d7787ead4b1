"""Solver benchmark (``make bench``): the Rust MPC against Python reference solvers.

Measured side by side in one run, single-threaded, and printed as markdown tables:

1. Per-step latency of ``Mpc.step`` through the bindings along the 8-track (closed loop on
   the quasi-static plant at 250 Hz from the model §9 start offset, one fixed schedule), then
   the same QPs (a subset) solved by cvxpy + Clarabel and by the clarabel Python API directly
   (problem data assembled once with scipy.sparse; only ``solve()`` is timed). All solvers
   use the Rust core's tolerances (1e-8).
2. The exact schedule search (``HybridMpc.solve``) on random states (model §7 error
   distribution), cold, as it was before its refinements (``search="plain"``) and now,
   interleaved instance by instance, next to the big-M MIQP of ``tests/reference.py`` in
   cvxpy + SCIP on a small subset.
3. Labelling throughput of ``pushpy dataset`` (``trainer.dataset.label_shard``) in a pool of
   2 worker processes, plain search and now, alternating shard batches in one run.

4. The offset-free overhead: default settings (the state estimator) against the observer and
   ``paper`` settings in lockstep closed loops (``--only overhead``); ``--only step`` prints
   ``Mpc.step`` p50 / p99 as JSON with APIs every build has, for A/B runs of two builds (``PYTHONPATH`` to the other build).

Warm-started and budgeted search in closed loop: ``cargo run --release -p pushcore --example
hybrid_bench`` (also run by ``make bench``).

Usage: ``python python/pushpy/bench.py [--quick] [--steps N] [--search N] [--scip N]
[--labels N]``.
Needs the ``ref`` extra (cvxpy, clarabel, scipy, pyscipopt) and a source checkout (the
reference formulations live in ``tests/reference.py``).
"""

from __future__ import annotations

import os

# Single thread everywhere (BLAS in numpy/scipy; the Rust core and Clarabel are serial).
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

import pushpy  # noqa: E402
from pushpy import shipped  # noqa: E402
from pushpy._host import machine  # noqa: E402

RATE = 250.0
START_OFFSET = np.array([0.0, 0.02, 0.1, 0.0])
# The Rust core's Clarabel settings (MpcSettings::paper), for a like-for-like comparison.
RUST_TOL = dict(
    tol_gap_abs=1e-8,
    tol_gap_rel=1e-8,
    tol_feas=1e-8,
    tol_infeas_abs=1e-8,
    tol_infeas_rel=1e-8,
    max_iter=100,
)


def _reference():
    tests = Path(__file__).resolve().parents[2] / "tests"
    if not (tests / "reference.py").exists():
        sys.exit(f"bench.py needs the source checkout: {tests / 'reference.py'} not found")
    sys.path.insert(0, str(tests))
    import reference  # noqa: PLC0415

    return reference


def pct(a, q) -> float:
    return float(np.percentile(np.asarray(a, dtype=float), q)) if len(a) else math.nan


def ms(v: float) -> str:
    return "-" if not math.isfinite(v) else (f"{v * 1e3:.3f}" if v < 0.01 else f"{v * 1e3:.1f}")


def run_track(kind: str, schedule: str, steps: int):
    """Closed loop on the plant; returns per-step (t, x) and latencies."""
    pusher = pushpy.PointPusher() if kind == "point" else pushpy.LinePusher()
    track = pushpy.Track.eight()
    mpc = pushpy.Mpc(pusher=kind, track=track)
    x0, _ = track.nominal(0.0, pusher)
    plant = pushpy.Plant(np.asarray(x0) + START_OFFSET, pusher)
    dt = 1.0 / RATE
    # Warm-up (first calls touch fresh memory).
    for _ in range(20):
        mpc.step(0.0, plant.state, schedule)
    wall, internal, points, fallbacks, objective = [], [], [], 0, []
    for k in range(steps):
        t = k * dt
        x = np.asarray(plant.state)
        if abs(x[3]) > pusher.p_max:  # never expected on the nominal run
            break
        t0 = time.perf_counter()
        r = mpc.step(t, x, schedule)
        wall.append(time.perf_counter() - t0)
        internal.append(r.solve_time)
        objective.append(r.objective)
        fallbacks += r.fallback != "none"
        points.append((t, x.copy()))
        plant.step(r.command, dt)
    err = float(np.hypot(*(np.asarray(plant.state)[:2] - np.asarray(track.nominal(steps * dt, pusher)[0])[:2])))
    return dict(wall=wall, internal=internal, points=points, fallbacks=fallbacks, final_error=err, mpc=mpc)


def time_cvxpy(ref, kind, points, schedule):
    wall, solver, objs = [], [], []
    for t, x in points:
        hz = ref.horizon(kind, t, x)
        r = ref.solve_schedule(hz, schedule, **RUST_TOL)
        wall.append(r.wall_time)
        solver.append(r.solve_time)
        objs.append(r.objective)
    return wall, solver, objs


def time_clarabel(ref, kind, points, schedule):
    times, objs, iters = [], [], []
    for t, x in points:
        hz = ref.horizon(kind, t, x)
        solver, read = ref.clarabel_solver(hz, schedule, **RUST_TOL)
        t0 = time.perf_counter()
        sol = solver.solve()
        times.append(time.perf_counter() - t0)
        objs.append(read(sol)[0])
        iters.append(sol.iterations)
    return times, objs, iters


def latency_table(ref, kinds, schedule, steps, n_ref):
    rows = []
    notes = []
    for kind in kinds:
        tr = run_track(kind, schedule, steps)
        idx = np.linspace(0, len(tr["points"]) - 1, min(n_ref, len(tr["points"]))).astype(int)
        pts = [tr["points"][i] for i in idx]
        rust_obj = []
        for t, x in pts:
            rust_obj.append(tr["mpc"].solve_qp(t, x, schedule)["objective"])
        cv_wall, cv_solver, cv_obj = time_cvxpy(ref, kind, pts, schedule)
        cl_t, cl_obj, cl_it = time_clarabel(ref, kind, pts, schedule)
        base = pct(tr["wall"], 50)
        entries = [
            ("Rust `Mpc.step` (bindings, wall)", tr["wall"]),
            ("Rust `Mpc.step` (internal `solve_time`)", tr["internal"]),
            ("cvxpy + Clarabel (`solve()` wall)", cv_wall),
            ("cvxpy + Clarabel (solver time only)", cv_solver),
            ("clarabel Python API (`solve()` only)", cl_t),
        ]
        for name, v in entries:
            p50 = pct(v, 50)
            rows.append(f"| {kind} | {name} | {len(v)} | {ms(p50)} | {ms(pct(v, 99))} | {ms(max(v))} | {p50 / base:.1f}x |")
        rel = lambda a, b: max(abs(p - q) / max(abs(q), 1e-12) for p, q in zip(a, b, strict=False))  # noqa: E731
        notes.append(
            f"{kind}: {len(tr['wall'])} steps, {tr['fallbacks']} fallbacks, final position error "
            f"{tr['final_error'] * 1e3:.2f} mm; on the {len(pts)} shared QPs max rel objective diff "
            f"Rust vs cvxpy {rel(rust_obj, cv_obj):.1e}, vs clarabel-py {rel(rust_obj, cl_obj):.1e}; "
            f"clarabel-py iterations median {int(np.median(cl_it))}"
        )
    head = [
        f"### Convex MPC per-step latency (schedule `{schedule}`, 250 Hz closed loop on the plant)",
        "",
        "| pusher | solver | n | p50 [ms] | p99 [ms] | max [ms] | p50 / Rust |",
        "|---|---|---|---|---|---|---|",
    ]
    return head + rows + [""] + [f"* {n}" for n in notes]


def _controller(ctrl: str, kind: str, track, model: Path, variant: str):
    extra = {"paper": {"paper": True}, "observer": {"estimator": False}, "default": {}}[variant]
    if ctrl == "Mpc.step":
        mpc = pushpy.Mpc(pusher=kind, track=track, **extra)
        return lambda t, x: mpc.step(t, x, "00000000")
    return pushpy.LearnedMpc(str(model), pusher=kind, track=track, **extra).step


def overhead_table(kinds, steps: int, models: Path):
    """Default settings (the state estimator, steady-state target, integral action) against
    the offset-free observer (``estimator=False``, the square's default with the ideal camera) and
    ``paper`` settings, side by side.

    Three closed loops on the plant advance in lockstep, one step each in turn, so all see
    the same machine load: the fixed-schedule ``Mpc.step`` (the quantity of the 0.72 / 0.81 ms
    reference) and the learned controller ``LearnedMpc.step`` (the control step).
    """
    rows = []
    for kind in kinds:
        pusher = pushpy.PointPusher() if kind == "point" else pushpy.LinePusher()
        track = pushpy.Track.eight()
        model = models / f"{kind}.safetensors"
        for ctrl in ("Mpc.step", "LearnedMpc.step"):
            if ctrl == "LearnedMpc.step" and not model.exists():
                continue

            x0, _ = track.nominal(0.0, pusher)
            loops: dict[str, tuple[Any, pushpy.Plant, list[float]]] = {}
            for name in ("paper", "observer", "default"):
                plant = pushpy.Plant(np.asarray(x0) + START_OFFSET, pusher)
                loops[name] = (_controller(ctrl, kind, track, model, name), plant, [])
            dt = 1.0 / RATE
            for k in range(-20, steps):  # 20 warm-up steps (fresh memory), not timed
                t = max(k, 0) * dt
                for step, plant, wall in loops.values():
                    x = np.asarray(plant.state)
                    t0 = time.perf_counter()
                    r = step(t, x)
                    el = time.perf_counter() - t0
                    if k >= 0:
                        wall.append(el)
                        plant.step(r.command, dt)
            pw, ow, dw = loops["paper"][2], loops["observer"][2], loops["default"][2]
            rows.append(
                f"| {kind} | `{ctrl}` | {len(dw)} | {ms(pct(pw, 50))} / {ms(pct(pw, 99))} | "
                f"{ms(pct(ow, 50))} / {ms(pct(ow, 99))} | {ms(pct(dw, 50))} / {ms(pct(dw, 99))} | "
                f"{pct(ow, 99) / pct(pw, 99):.2f}x | {pct(dw, 99) / pct(ow, 99):.2f}x |"
            )
    return [
        "### Offset-free overhead: default (estimator) vs observer vs `paper` settings, same run (250 Hz, plant)",
        "",
        "| pusher | step | n | paper p50 / p99 [ms] | observer p50 / p99 [ms] | default p50 / p99 [ms] "
        "| p99 observer / paper | p99 default / observer |",
        "|---|---|---|---|---|---|---|---|",
        *rows,
    ]


def search_table(ref, kinds, n_search, n_scip, seed=7):
    rows, notes = [], []
    for kind in kinds:
        rng = np.random.default_rng(seed)
        track = pushpy.Track.eight()
        hyb = pushpy.HybridMpc(pusher=kind, track=track)
        plain = pushpy.HybridMpc(pusher=kind, track=track, search="plain")
        inst = []
        for _ in range(n_search):
            t = float(rng.uniform(0.0, track.period))
            inst.append((t, ref.sample_state(rng, kind, t, track)))
        secs, nodes, walls, objs = [], [], [], []
        p_secs, p_nodes, mismatches = [], [], 0
        for t, x in inst:
            plain.forget()
            r = plain.search(t, x)
            p_label, p_obj, p_st = r.schedule, r.objective, r.stats
            p_secs.append(p_st["seconds"])
            p_nodes.append(p_st["nodes"])
            hyb.forget()
            t0 = time.perf_counter()
            r = hyb.search(t, x)
            label, obj, st = r.schedule, r.objective, r.stats
            walls.append(time.perf_counter() - t0)
            secs.append(st["seconds"])
            nodes.append(st["nodes"])
            objs.append(obj)
            mismatches += label != p_label or abs(obj - p_obj) > 1e-9 * (1 + abs(p_obj))
        rows.append(
            f'| {kind} | Rust exact search, before (`search="plain"`), cold | {len(p_secs)} | '
            f"{ms(pct(p_secs, 50))} | {ms(pct(p_secs, 95))} | {ms(max(p_secs))} | {int(pct(p_nodes, 50))} | "
            f"{int(pct(p_nodes, 95))} |"
        )
        rows.append(
            f"| {kind} | Rust exact search (`HybridMpc.solve`), cold | {len(secs)} | {ms(pct(secs, 50))} | "
            f"{ms(pct(secs, 95))} | {ms(max(secs))} | {int(pct(nodes, 50))} | {int(pct(nodes, 95))} |"
        )
        notes.append(
            f"{kind}: before/now median time {pct(p_secs, 50) / pct(secs, 50):.2f}x, "
            f"{mismatches} label or objective mismatches in {len(inst)}"
        )
        s_secs, s_wall, s_nodes, diffs, pdiffs = [], [], [], [], []
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Solution may be inaccurate", UserWarning)
            for (t, x), obj in zip(inst[:n_scip], objs[:n_scip], strict=False):
                t0 = time.perf_counter()
                mi = ref.solve_miqp(ref.horizon(kind, t, x), time_limit=60.0)
                s_wall.append(time.perf_counter() - t0)
                s_secs.append(mi.seconds)
                s_nodes.append(mi.nodes)
                diffs.append(abs(obj - mi.objective) / abs(mi.objective))
                pdiffs.append(abs(obj - mi.polished) / abs(mi.polished))
        if s_secs:
            rows.append(
                f"| {kind} | cvxpy + SCIP big-M MIQP (SCIP time) | {len(s_secs)} | {ms(pct(s_secs, 50))} | "
                f"{ms(pct(s_secs, 95))} | {ms(max(s_secs))} | {int(pct(s_nodes, 50))} | "
                f"{int(pct(s_nodes, 95))} |"
            )
            rows.append(
                f"| {kind} | cvxpy + SCIP (incl. bounds + compile) | {len(s_wall)} | {ms(pct(s_wall, 50))} | "
                f"{ms(pct(s_wall, 95))} | {ms(max(s_wall))} | | |"
            )
            notes.append(
                f"{kind}: SCIP/Rust median time {pct(s_secs, 50) / pct(secs[:n_scip], 50):.0f}x on the same "
                f"{len(s_secs)} instances; max rel objective diff to SCIP {max(diffs):.1e} (raw), "
                f"{max(pdiffs):.1e} (SCIP's schedule re-solved by the reference QP)"
            )
    head = [
        "### Exact mode-schedule search (model §6) on random states",
        "",
        "| pusher | method | n | median [ms] | p95 [ms] | max [ms] | median nodes | p95 nodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    return head + rows + [""] + [f"* {n}" for n in notes]


def _label(cfg, index: int, search: str, hint: str | None = None) -> int:
    from trainer.dataset import label_shard

    return len(label_shard(cfg, "train", index, search, hint).columns["t"])


def dataset_table(kinds, n_labels: int, workers: int = 2, shard: int = 100):
    """Labels per second of the dataset pipeline's workers: the plain search, the search
    without a hint (``--hint none``) and what ``pushpy dataset`` runs (the shipped model's
    hint), on the same shards, in rounds that rotate their order (machine noise hits all
    alike)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from trainer.dataset import DatasetConfig, resolve_hint

    rows = []
    for kind in kinds:
        cfg = DatasetConfig(pusher=kind, n_train=n_labels, n_val=0, shard_size=shard)
        shards = list(range(cfg.shards("train")))
        hint = resolve_hint(cfg, "auto")
        variants = {
            'before (`search="plain"`)': ("plain", None),
            "now, `--hint none`": ("default", None),
            f"now, `--hint auto` ({Path(hint).name if hint else 'no shipped model'})": ("default", hint),
        }
        spent = dict.fromkeys(variants, 0.0)
        count = dict.fromkeys(variants, 0)
        names = list(variants)
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            for search, h in variants.values():  # warm up the workers' solvers (construction, imports)
                list(ex.map(_label, [cfg] * workers, [0] * workers, [search] * workers, [h] * workers))
            for k, r in enumerate(range(0, len(shards), 2 * workers)):
                batch = shards[r : r + 2 * workers]
                for name in names[k % 3 :] + names[: k % 3]:
                    search, h = variants[name]
                    t0 = time.perf_counter()
                    n = len(batch)
                    count[name] += sum(ex.map(_label, [cfg] * n, batch, [search] * n, [h] * n))
                    spent[name] += time.perf_counter() - t0
        for name in names:
            rows.append(f"| {kind} | {name} | {count[name]} | {count[name] / spent[name]:.0f} |")
        rows.append(f"| {kind} | ratio now (hint) / before | | {spent[names[0]] / spent[names[2]]:.2f}x |")
    head = [
        f"### Labelling throughput (`pushpy dataset` workers, {workers} processes)",
        "",
        "| pusher | search | labels | labels/s |",
        "|---|---|---|---|",
    ]
    return head + rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer instances (< 5 min)")
    ap.add_argument("--steps", type=int, default=None, help="MPC steps per pusher (2000)")
    ap.add_argument("--ref", type=int, default=None, help="QPs solved by the Python references (50)")
    ap.add_argument("--search", type=int, default=None, help="exact-search instances (200; quick 50)")
    ap.add_argument("--scip", type=int, default=None, help="SCIP instances (5; quick 3)")
    ap.add_argument("--schedule", default="00000000", help="fixed schedule of the latency run")
    ap.add_argument("--pusher", choices=["point", "line", "both"], default="both")
    ap.add_argument("--labels", type=int, default=None, help="labels per search in the throughput run (2000)")
    ap.add_argument(
        "--only",
        choices=["all", "dataset", "overhead", "step"],
        default="all",
        help="run only one table; step: Mpc.step p50 / p99 per pusher as JSON, with APIs every build has, "
        "for A/B runs of two builds (README, Measured)",
    )
    a = ap.parse_args(argv)
    steps = a.steps or 2000
    n_ref = a.ref or (30 if a.quick else 50)
    n_search = a.search or (50 if a.quick else 200)
    n_scip = a.scip if a.scip is not None else (3 if a.quick else 5)
    kinds = ["point", "line"] if a.pusher == "both" else [a.pusher]
    n_labels = a.labels or (400 if a.quick else 2000)
    if a.only == "step":
        res: dict[str, Any] = {"machine": machine()}
        for kind in kinds:
            wall = run_track(kind, a.schedule, steps)["wall"]
            res[kind] = [pct(wall, 50) * 1e3, pct(wall, 99) * 1e3]
        print(json.dumps(res))
        return 0
    t0 = time.perf_counter()
    out = [
        f"## pushpy bench ({'quick' if a.quick else 'full'}; pushpy {pushpy.__version__}, "
        f"numpy {np.__version__}, single thread)",
        "",
        f"Machine: {machine()}.",
        "",
    ]
    if a.only == "all":
        ref = _reference()
        out += latency_table(ref, kinds, a.schedule, steps, n_ref)
        out += [""]
        out += search_table(ref, kinds, n_search, n_scip)
        out += [""]
    if a.only in ("all", "overhead"):
        out += overhead_table(kinds, steps, shipped.MODELS_DIR)
        out += [""]
    if a.only in ("all", "dataset"):
        out += dataset_table(kinds, n_labels)
    out += ["", f"_total bench time {time.perf_counter() - t0:.0f} s_"]
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
