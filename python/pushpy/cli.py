"""The ``pushpy`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def _openloop(args: argparse.Namespace) -> int:
    from pushpy import openloop

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = {}
    for kind in ("point", "line"):
        rows[kind] = openloop.run(kind, out, offset=(0.0, 0.0, 0.0, 0.0))
        rows[kind + " (offset 20 mm, 0.1 rad)"] = openloop.run(kind, out / "offset", offset=(0.0, 0.02, 0.1, 0.0))
    print("open-loop plant demo (no feedback), first lobe of the 8-track")
    print(f"{'case':<36} {'final error [mm]':>17} {'max error [mm]':>15}")
    for k, r in rows.items():
        print(f"{k:<36} {1e3 * r['final_position_error_m']:>17.3f} {1e3 * r['max_position_error_m']:>15.3f}")
    from pushpy.laps import write_text

    write_text(out / "openloop.json", json.dumps(rows, indent=2) + "\n")
    print(f"plots in {out}/")
    return 0


#: What ``pushpy demo`` runs: 3 laps of the point pusher on the square (the quick first look,
#: about 2 minutes on two cores) or, with ``--full`` (``make experiments``), 7 laps of both
#: pushers on the square and of the point pusher on the disk (model §11). Each runs on the
#: built-in plant and on MuJoCo.
DEMO_QUICK = (("point", "square"),)
DEMO_FULL = (("point", "square"), ("line", "square"), ("point", "disk"))
DEMO_LAPS = {"quick": 3.0, "full": 7.0}


def _demo(args: argparse.Namespace) -> int:
    """Nominal laps with the learned controller (fom if no model yet) on the built-in plant
    (``OUT/point``, ...) and on MuJoCo (``OUT/point-mujoco``, ...)."""
    from pushpy import laps, shipped

    out = Path(args.out)
    models = Path(args.models) if args.models is not None else shipped.MODELS_DIR
    plants = ["builtin"] if args.no_mujoco else ["builtin", "mujoco"]
    runs = DEMO_FULL if args.full else DEMO_QUICK
    n_laps = args.laps if args.laps is not None else DEMO_LAPS["full" if args.full else "quick"]
    for plant in plants:
        for kind, slider in runs:
            stem = shipped.model_stem(kind, slider)
            model = models / f"{stem}.safetensors"
            controller = "learned"
            if not model.is_file():
                print(f"note: {model} not found (not trained yet?); running the family-of-modes baseline (fom) for the "
                      f"{stem} pusher instead", file=sys.stderr)  # fmt: skip
                controller = "fom"
            name = stem if plant == "builtin" else f"{stem}-{plant}"
            cfg = laps.LapsConfig(pusher=kind, slider=slider, controller=controller, model=str(model), laps=n_laps,
                                  scenario="nominal", plant=plant, out=str(out / name), progress=not args.quiet)  # fmt: skip
            r = laps.resolve(cfg)
            _, m, paths = laps.run(r)
            print(laps.metrics_table(m, title=laps.run_title(r)))
            print(f"outputs in {r.out}/: " + ", ".join(p.name for p in paths.values()) + "\n")
    if not args.full:
        print(f"This was {n_laps:g} laps of the point pusher on the square. The full set (7 laps of both pushers on the "
              "square and of the point pusher on the disk, each on both plants) is `make experiments` or "
              "`pushpy demo --full`.")  # fmt: skip
    return 0


def _json_object(text: str) -> dict:
    """A JSON object given inline (``{...}``) or as the path of a file holding one."""
    try:
        data = json.loads(text if text.lstrip()[:1] in ("{", "[") else Path(text).read_text())
    except OSError as e:
        raise argparse.ArgumentTypeError(f"cannot read {text}: {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"invalid JSON ({e})") from None
    if not isinstance(data, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {type(data).__name__}")
    return data


def _laps(args: argparse.Namespace) -> int:
    from pushpy import laps

    keys = laps.SCENARIO_KEYS
    overrides = {k: getattr(args, k) for k in keys if hasattr(args, k)}
    base = laps.load_scenario(args.scenario_file).get("sensing") if args.scenario_file else None
    overrides["sensing"] = _sensing_arg(args, base)
    cfg = laps.config_from(overrides, args.scenario_file)
    cfg.mcap = not args.no_mcap
    cfg.progress = not args.quiet
    cfg.video = args.video
    r = laps.resolve(cfg)
    _, m, paths = laps.run(r)
    if args.json:
        print(json.dumps({"config": r.as_json(), "metrics": m}, indent=2))
    else:
        print(laps.metrics_table(m, title=laps.run_title(r)))
        if not args.quiet:
            print(f"outputs in {r.out}/: " + ", ".join(p.name for p in paths.values()))
    return 0


def _compare(args: argparse.Namespace) -> int:
    from pushpy import laps

    if args.miqp_rate <= 0 or args.rate <= 0:
        raise ValueError("rates must be > 0")
    doc, paths = laps.compare(args.pusher, args.scenario, laps=args.laps, out=args.out, model=args.model,
                              miqp_rate=args.miqp_rate, rate=args.rate, progress=not args.quiet, mpc=args.mpc,
                              plant=args.plant or "builtin", mujoco=args.mujoco, robot=args.robot,
                              slider=args.slider, allow_model_mismatch=bool(args.allow_model_mismatch),
                              sensing=_sensing_arg(args),
                              compute_charge=args.compute_charge if args.compute_charge is not None else "measured",
                              estimator=args.estimator)  # fmt: skip
    print(laps.compare_table(doc))
    print(f"wrote {paths['md']} and {paths['json']}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from pushpy import laps

    doc, paths = laps.sweep(args.pusher, args.controller, laps=args.laps, rate=args.rate, model=args.model,
                            out=args.out, progress=not args.quiet, mpc=args.mpc, plant=args.plant or "builtin",
                            mujoco=args.mujoco, robot=args.robot, slider=args.slider,
                            allow_model_mismatch=bool(args.allow_model_mismatch), sensing=_sensing_arg(args),
                            compute_charge=args.compute_charge, estimator=args.estimator)  # fmt: skip
    print(laps.sweep_table(doc))
    print(f"wrote {paths['md']} and {paths['json']}")
    return 0 if all(row["tracking"] for row in doc["rows"]) else 1


def _dataset(args: argparse.Namespace) -> int:
    from pushpy._extras import require

    require("pyarrow", "train", "pushpy dataset")
    if args.ray or args.ray_address:
        require("ray", "train", "pushpy dataset --ray")
    from trainer import dataset as ds

    slider, slider_params = _dataset_slider(args)
    defaults = ds.DatasetConfig(pusher=args.pusher, slider=slider, slider_params=slider_params)
    n_train = args.n_train if args.n_train is not None else (117_630 if args.pusher == "point" else 79_410)
    n_val = args.n_val if args.n_val is not None else (58_815 if args.pusher == "point" else n_train // 2)
    cfg = ds.DatasetConfig(pusher=args.pusher, slider=slider, n_train=n_train, n_val=n_val, seed=args.seed,
                           shard_size=args.shard_size, symmetry=False if args.no_symmetry else None,
                           radius=defaults.radius, speed=defaults.speed, mpc=args.mpc,
                           slider_params=slider_params, pusher_params=args.pusher_params)  # fmt: skip
    executor = "ray" if (args.ray or args.ray_address) else "pool"
    m = ds.generate(cfg, args.out, executor=executor, workers=args.workers, ray_address=args.ray_address,
                    progress=not args.quiet, hint=args.hint)  # fmt: skip
    print(json.dumps({"out": args.out, "complete": m["complete"], "digest": m["digest"], "counts": m["counts"]}))
    return 0


def _dataset_slider(args: argparse.Namespace) -> tuple[str, dict[str, Any] | None]:
    """The dataset's named slider and its parameter overrides: ``--slider`` (``--face`` on the
    tee), or ``--shape FILE`` (an outline, model §14: every parameter of the polygon), under
    ``--slider-params``."""
    params = dict(getattr(args, "slider_params", None) or {})
    shape = getattr(args, "shape", None)
    if shape is not None:
        from pushpy import shapes

        sl = shapes.load(shape, face=args.face)
        return "square", {**sl.params, **params}
    if args.face is not None:
        if args.slider != "tee":
            raise ValueError("--face needs a polygon slider (--slider tee or --shape FILE)")
        params["face"] = int(args.face)
    return args.slider, params or None


def _goal(args: argparse.Namespace) -> int:
    from pushpy.goal_bench import GoalBenchmark, benchmark

    plants = ["builtin", "mujoco"] if args.plant == "both" else [args.plant]
    shapes = ["tee", "square"] if args.shape == "both" else [args.shape]
    noise = (float(args.noise[0]), float(args.noise[1]))
    tasks = [GoalBenchmark(plant=p, shape=s, mu_p=args.mu_p, rate=args.rate, noise=noise, backend=args.backend,
                           push_tracker=args.push_tracker, driver=args.driver)
             for p in plants for s in shapes]  # fmt: skip
    rep = benchmark(tasks, args.episodes, first_seed=args.first_seed, out=args.out, workers=args.workers,
                    progress=not args.quiet)  # fmt: skip
    print(rep["table"])
    print(f"wrote {args.out}/goal.md, {args.out}/goal.json")
    return 0


def _planner_backend_flag(p: argparse.ArgumentParser) -> None:
    from pushpy.goal import BACKENDS, DEFAULT_BACKEND

    p.add_argument("--backend", choices=BACKENDS, default=DEFAULT_BACKEND,
                   help=f"the goal planner: NumPy's (driven directly) or the Rust core's (behind pushpy.Robot; "
                        f"default {DEFAULT_BACKEND})")  # fmt: skip


def _pusht(args: argparse.Namespace) -> int:
    from pushpy.pusht_bench import benchmark, table

    rep = benchmark(args.episodes, first_seed=args.first_seed, out=args.out, executor=args.executor,
                    workers=args.workers, address=args.address, videos=args.videos, progress=not args.quiet,
                    backend=args.backend)  # fmt: skip
    print(table(rep["summary"], rep["summary"]["machine"]))
    print("wrote " + ", ".join(rep["files"]))
    return 0


def _shape(args: argparse.Namespace) -> int:
    """Checks an outline, computes its limit surface and says what runs on it."""
    from pushpy import shapes

    slider = shapes.slider_of(args.outline, args.face)
    if slider.shape != "polygon":
        raise ValueError(f"{args.outline}: pushpy shape takes a polygon (tee or an outline file)")
    d = shapes.describe(slider, pusher_radius=args.pusher_radius, line_width=args.line_width)
    print(json.dumps(d, indent=2) if args.json else shapes.report(d))
    return 0


#: The dataset `pushpy train --shape` labels for a new outline: a fifth of the paper's, so that
#: labelling and training fit in about 20 minutes on 2 cores (docs/shapes.md).
SHAPE_DATASET = {"n_train": 16_000, "n_val": 4_000, "shard_size": 1_000}


def _train_dataset(args: argparse.Namespace) -> str:
    """``pushpy train --shape FILE`` (or ``--slider tee``) without ``--data``: labels (or resumes)
    ``OUT/dataset`` for that slider and face first, and returns it."""
    if args.shape is None and args.slider != "tee":
        raise ValueError("give --data, or --shape FILE / --slider tee to label a dataset for that slider first")
    from pushpy._extras import require

    require("pyarrow", "train", "pushpy train --shape")
    from trainer import dataset as ds

    slider, params = _dataset_slider(args)
    n_train = args.n_train if args.n_train is not None else SHAPE_DATASET["n_train"]
    n_val = args.n_val if args.n_val is not None else SHAPE_DATASET["n_val"]
    cfg = ds.DatasetConfig(pusher=args.pusher, slider=slider, slider_params=params, n_train=n_train, n_val=n_val,
                           shard_size=SHAPE_DATASET["shard_size"], seed=args.seed)  # fmt: skip
    if not cfg.symmetry:
        print("pushpy train: note: this face is not its own mirror image: labelled without the mirror, with errors "
              "at every scale, for a classifier that reads the turn direction (docs/shapes.md)",
              file=sys.stderr)  # fmt: skip
    out = Path(args.out) / "dataset"
    m = ds.generate(cfg, out, workers=args.workers, progress=not args.quiet, hint="auto")
    print(json.dumps({"dataset": str(out), "complete": m["complete"], "counts": m["counts"]}))
    return str(out)


def _train(args: argparse.Namespace) -> int:
    from pushpy._extras import require

    require("torch", "train", "pushpy train")
    require("pyarrow", "train", "pushpy train")
    from trainer.train import TrainConfig, train

    if args.data is None:
        args.data = _train_dataset(args)
    elif args.shape is not None or args.face is not None:
        raise ValueError("--shape and --face label a dataset: give them without --data")
    if args.slider is not None:
        manifest = Path(args.data) / "manifest.json"
        got = json.loads(manifest.read_text())["config"].get("slider", "square") if manifest.exists() else None
        if got is not None and got != args.slider:
            raise ValueError(f"--slider {args.slider}: the dataset in {args.data} is labelled for the {got}")
    cfg = TrainConfig(architecture=args.architecture, epochs=args.epochs, seed=args.seed,
                      regret_samples=args.regret_samples)  # fmt: skip
    report = train(args.data, args.out, cfg, assume_settings=args.assume_settings)
    acc = report["segment_accuracy"]
    print("segment accuracy: " + " ".join(f"{a:.3f}" for a in acc))
    print(f"schedule accuracy: {report['schedule_accuracy']:.3f}")
    r = report["regret"]
    print(f"cost regret: median {100 * r['median']:.3f} %, p95 {100 * r['p95']:.3f} %, infeasible {r['infeasible']}")
    print(f"wrote {report['model_path']}, .report.json, .accuracy.png")
    return 0


def _modemap(args: argparse.Namespace) -> int:
    from pushpy import modemap
    from pushpy.laps import default_model

    if args.slider == "disk" and args.pusher != "point":
        raise ValueError("the disk takes the point pusher only")
    model = args.model if args.model is not None else default_model(args.pusher, args.slider)
    if not Path(model).exists():
        print(f"note: {model} not found: drawing the exact search's map only", file=sys.stderr)
    res = modemap.modemap(args.pusher, model, args.out, t=args.t, extent=args.extent, n=args.grid, slider=args.slider)
    print(json.dumps(res))
    return 0


def _robot_sim(args: argparse.Namespace) -> int:
    from pushpy.node import robot_sim

    cfg = robot_sim.RobotSimConfig(
        plant=args.plant, pusher=args.pusher, slider=args.slider, duration=args.duration or None,
        endpoint=args.endpoint, prefix=args.prefix, plant_step=args.plant_step, command_timeout=args.command_timeout,
        sensing=_sensing_arg(args), seed=args.seed, pusher_start_gap=args.pusher_start_gap, mujoco=args.mujoco,
        out=args.out, goal=tuple(args.goal) if args.goal is not None else None,
        goal_tolerance=tuple(args.goal_tolerance),
    )  # fmt: skip
    rep = robot_sim.run(cfg)
    print(robot_sim.summary(rep))
    print(f"wrote {Path(args.out) / 'robot_sim.json'} and {Path(args.out) / 'trace.npz'}")
    return 0


def _serve(args: argparse.Namespace) -> int:
    import os

    from pushpy.node import serve

    estimator: Any = None
    if args.estimator is not None:
        estimator = {"on": True, "off": False}.get(args.estimator)
        if estimator is None:
            estimator = _json_object(args.estimator)
    robot = dict(args.robot or {})
    if args.tip_radius is not None:
        robot["tip_radius"] = args.tip_radius
    watchdog = {"stale_after": args.stale_after} if args.stale_after is not None else {}
    duration = args.duration
    if args.laps is not None:
        from pushpy import Track

        duration = args.laps * float(Track.eight().period or 0.0)
    auto = args.rate == "auto"
    if not auto:
        try:
            rate = float(args.rate)
        except ValueError:
            print(f"pushpy serve: error: --rate {args.rate!r}: a rate in Hz or 'auto'", file=sys.stderr)
            return 2
    else:
        rate = serve.RATES[0]
    kw: dict[str, Any] = dict(
        pusher=args.pusher, slider=args.slider, controller=args.controller, model=args.model,
        duration=duration, listen=args.listen, connect=args.connect, prefix=args.prefix,
        foxglove=None if args.foxglove == "off" else args.foxglove, mcap=args.mcap, view_rate=args.view_rate,
        summary=args.summary, estimator=estimator, mpc=args.mpc, robot=robot, watchdog=watchdog,
        search_budget=args.search_budget, allow_model_mismatch=bool(args.allow_model_mismatch),
        realtime=args.realtime, clock=args.clock, goal=args.goal, goal_planner=args.goal_planner,
    )  # fmt: skip
    cfg = serve.node_config(rate=rate, **kw)
    if args.measure_step is not None:
        print(json.dumps(serve.measure_step(cfg, args.measure_step)))
        return 0
    if auto:
        if args.controller == "miqp":
            print("pushpy serve: error: --rate auto: the search's budget is a share of the period; give a rate",
                  file=sys.stderr)  # fmt: skip
            return 2
        rate, m = serve.pick_rate(cfg)
        print(json.dumps({"event": "rate", "rate": rate, "step_p99_ms": m["p99_ms"], "share": serve.STEP_SHARE}))
        cfg = serve.node_config(rate=rate, **kw)
    if args.print_config:
        print(json.dumps(cfg, indent=2))
        return 0
    argv = serve.node_argv(cfg)
    sys.stdout.flush()
    os.execv(argv[0], argv)  # the node takes this process over: signals reach it directly
    return 0  # pragma: no cover


def _serve_parser(sub: Any) -> None:
    sv = sub.add_parser("serve", help="the controller node (pushpy-node): the robot layer at a fixed rate behind "
                        "Zenoh, with watchdogs and a Foxglove live view (docs/node.md)")  # fmt: skip
    sv.add_argument("--pusher", choices=["point", "line"], default="point")
    sv.add_argument("--slider", choices=["square", "disk", "tee"], default="square", help="the tee: its face 0")
    sv.add_argument("--controller", choices=["learned", "miqp", "fom", "stick"], default="learned")
    sv.add_argument("--model", default=None,
                    help="classifier weights (default: the shipped model; a hint for miqp; 'none': no hint)")  # fmt: skip
    sv.add_argument("--rate", default="250",
                    help="control rate [Hz], or 'auto': the fastest of 250, 200, 160, 125, 100, 80, 50, 40, 25 Hz "
                    "at which the step's measured p99 takes at most 40 %% of a period (not for miqp)")  # fmt: skip
    sv.add_argument("--measure-step", type=float, default=None, metavar="SECONDS",
                    help="measure the node's step on this machine (SECONDS of track time against the built-in "
                    "plant, one step a period), print it as JSON and exit")  # fmt: skip
    sv.add_argument(
        "--duration", type=float, default=None, help="track time after which the node stops [s] (default: never)"
    )
    sv.add_argument("--laps", type=float, default=None, help="stop after this many laps of the 8-track")
    sv.add_argument("--listen", default="tcp/127.0.0.1:7447", help="Zenoh endpoint the node listens on")
    sv.add_argument("--connect", default=None, help="Zenoh endpoint the node connects to (a router, a remote robot)")
    sv.add_argument("--prefix", default="pushpy", help="key prefix of measurement, command, status")
    sv.add_argument("--foxglove", default="127.0.0.1:8765", help="Foxglove WebSocket host:port (port 0: any), or off")
    sv.add_argument("--mcap", default=None, help="also write the live view's channels to this MCAP file")
    sv.add_argument("--view-rate", type=float, default=50.0, help="live view messages per second")
    sv.add_argument("--summary", default=None, help="write the run's summary (JSON) here at exit")
    sv.add_argument("--estimator", default=None, metavar="on|off|JSON",
                    help="the state estimator (default: on, off with paper MPC settings; off: the observer)")  # fmt: skip
    sv.add_argument("--mpc", type=_json_object, default=None, metavar="JSON", help="MPC settings overrides")
    sv.add_argument("--robot", type=_json_object, default=None, metavar="JSON", help="robot layer settings (model §12)")
    sv.add_argument("--tip-radius", type=float, default=None,
                    help="the pusher tip's radius [m] (robot setting; robot-sim --plant mujoco: 0.005)")  # fmt: skip
    sv.add_argument("--stale-after", type=float, default=None,
                    help="no measurement for this long: ramp down and stop [s] (default: 1.75 periods)")  # fmt: skip
    sv.add_argument("--search-budget", type=float, default=None, help="miqp: search budget per step [s]")
    sv.add_argument("--allow-model-mismatch", action="store_true")
    sv.add_argument("--no-realtime", dest="realtime", action="store_false",
                    help="do not ask for SCHED_FIFO for the control thread (asked by default)")  # fmt: skip
    sv.add_argument("--clock", choices=["monotonic", "realtime"], default="monotonic",
                    help="stamps and pacing: monotonic (one host) or realtime (synchronised hosts)")  # fmt: skip
    sv.add_argument("--goal", type=_json_object, default=None, metavar="JSON",
                    help="the goal task a goal message starts (pushpy.GoalTask keys: tolerance, planner, "
                         "workspace, finger_box, push_tracker, ...; the message gives the pose)")  # fmt: skip
    sv.add_argument("--goal-planner", choices=["thread", "loop"], default="thread",
                    help="run a goal's planner on a thread beside the control loop (default) or inside its step")  # fmt: skip
    sv.add_argument("--print-config", action="store_true", help="print the node's configuration and exit")
    sv.set_defaults(func=_serve)


def _robot_sim_parser(sub: Any) -> None:
    rs = sub.add_parser("robot-sim", help="a plant in real time behind the node's transport: publishes camera frames, "
                        "applies the newest command, stops the pusher when commands stop")  # fmt: skip
    rs.add_argument("--plant", choices=["builtin", "mujoco"], default="builtin", help="model §8 (default) or §10")
    rs.add_argument("--pusher", choices=["point", "line"], default="point")
    rs.add_argument("--slider", choices=["square", "disk", "tee"], default="square",
                    help="model §1 / §11 (point pusher) / §14 (the tee, face 0)")  # fmt: skip
    rs.add_argument("--duration", type=float, default=20.0, help="run time [s] (0: until SIGINT / SIGTERM)")
    rs.add_argument("--endpoint", default="tcp/127.0.0.1:7447", help="the node's Zenoh endpoint (its --listen)")
    rs.add_argument("--prefix", default="pushpy", help="key prefix (the node's --prefix)")
    rs.add_argument("--plant-step", type=float, default=0.001, help="plant step on the monotonic clock [s]")
    rs.add_argument("--command-timeout", type=float, default=0.02,
                    help="the plant's watchdog: no command for this long [s] and the pusher stops")  # fmt: skip
    rs.add_argument("--seed", type=int, default=0, help="sensing seed (noise and losses)")
    rs.add_argument("--pusher-start-gap", type=float, default=None,
                    help="start with the pusher this far behind the face [m] (mujoco only; default 0.02)")  # fmt: skip
    rs.add_argument("--mujoco", type=_json_object, default=None, metavar="JSON", help="MuJoCo scene settings")
    rs.add_argument("--out", default="out/robot-sim", help="output directory: robot_sim.json, trace.npz")
    rs.add_argument("--goal", type=float, nargs=3, default=None, metavar=("X", "Y", "THETA"),
                    help="ask the node to push the slider to this pose [m, m, rad] instead of the track "
                    "(point pusher; take the tee: the built-in plant touches the square on one face; "
                    "docs/node.md)")  # fmt: skip
    rs.add_argument("--goal-tolerance", type=float, nargs=2, default=(0.0, 0.0), metavar=("POS", "ANGLE"),
                    help="the goal's tolerances [m, rad] (0: the node's, 2 mm and 2 degrees by default)")  # fmt: skip
    _camera_flags(rs.add_argument_group("camera (model §13; rate 0: 250 Hz)"))
    rs.set_defaults(func=_robot_sim)


def _batch_flags(p: argparse.ArgumentParser) -> None:
    """The flags that compare and sweep pass on to each of their runs."""
    p.add_argument("--model", default=None, help="learned weights (default: the shipped pushpy/models/{pusher}.safetensors)")
    p.add_argument("--slider", choices=["square", "disk", "tee"], default="square", help="model §1 / §11 / §14 (tee)")
    p.add_argument("--mpc", type=_json_object, default=None, metavar="JSON", help="MPC settings over model §5, as for laps")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    _mismatch_flag(p)
    _plant_flags(p)
    _sensing_flags(p)


def _mismatch_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--allow-model-mismatch", action="store_true", default=None,
                   help="run a learned model labelled with other MPC settings, slider or pusher (or recording none); "
                        "the run warns and its metrics list the mismatch")  # fmt: skip


def _sensing_flags(p: argparse.ArgumentParser) -> None:
    """The sensing model (model §13) and the compute charge; the flags override the case's values."""
    g = p.add_argument_group("sensing (model §13) and compute")
    _camera_flags(g)
    g.add_argument("--estimator", type=_estimator_arg, default=None, metavar="on|off|JSON",
                   help="the state estimator (an EKF on pose and disturbance, told the camera; default: on "
                        "with any camera but the ideal one, and on a polygon with every camera; off with paper MPC "
                        "settings); off: the observer; "
                        "JSON: its settings")  # fmt: skip
    g.add_argument("--compute-charge", default=None, metavar="measured|SECONDS",
                   help="a command takes effect only once computed: the measured time or a fixed charge")  # fmt: skip


def _camera_flags(g: argparse._ArgumentGroup) -> None:
    """The camera of model §13: a case or settings, and the single flags over them (:func:`_sensing_arg`)."""
    g.add_argument("--sensing", default=None, metavar="CASE|JSON",
                   help="ideal (default), realistic, noisy, or a JSON object of sensing settings")  # fmt: skip
    g.add_argument("--camera-rate", type=float, default=None, help="camera frames per second (0: every control period)")
    g.add_argument("--slider-noise", type=float, default=None, help="slider position noise std [m]")
    g.add_argument("--slider-noise-theta", type=float, default=None, help="slider angle noise std [rad]")
    g.add_argument("--pusher-noise", type=float, default=None, help="pusher position noise std [m]")
    g.add_argument("--pusher-noise-theta", type=float, default=None, help="pusher angle noise std [rad]")
    g.add_argument("--frame-latency", type=float, default=None, help="camera latency [s]")
    g.add_argument("--drop-rate", type=float, default=None, help="share of frames lost, in [0, 1)")


def _estimator_arg(text: str) -> Any:
    if text in ("on", "off"):
        return text == "on"
    return _json_object(text)


#: Sensing flags and the SensingSettings field each sets.
_SENSING_FLAGS = {
    "camera_rate": "camera_rate",
    "slider_noise": "slider_position_std",
    "slider_noise_theta": "slider_angle_std",
    "pusher_noise": "pusher_position_std",
    "pusher_noise_theta": "pusher_angle_std",
    "frame_latency": "latency",
    "drop_rate": "drop_rate",
}


def _sensing_arg(args: argparse.Namespace, base: Any = None) -> Any:
    """The sensing of the command line: ``--sensing`` (a case or JSON) under the single flags."""
    v = getattr(args, "sensing", None)
    if v is None:
        v = base
    elif v.lstrip().startswith("{"):
        v = _json_object(v)
    flags = {field: getattr(args, f) for f, field in _SENSING_FLAGS.items() if getattr(args, f, None) is not None}
    if not flags:
        return v
    d = {"case": v} if isinstance(v, str) else dict(v or {})
    d.update(flags)
    return d


def _plant_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=["builtin", "mujoco"], default=None,
                   help="plant: the built-in quasi-static one (default) or MuJoCo (model §10)")  # fmt: skip
    p.add_argument("--mujoco", type=_json_object, default=None, metavar="JSON",
                   help='MuJoCo scene settings, e.g. \'{"ring_scale": 0.9, "servo_omega": 120}\'')  # fmt: skip
    p.add_argument("--robot", type=_json_object, default=None, metavar="JSON",
                   help='robot-layer settings (model §12), e.g. \'{"speed_limit": 0.1, "accel_limit": 2}\'')  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pushpy", description="Real-time hybrid MPC for planar pushing")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="`make demo`: 3 nominal laps of the point pusher on both plants "
                       "(--full: 7 laps of every pusher)")  # fmt: skip
    d.add_argument("--out", default="out", help="output directory (results in OUT/point, OUT/point-mujoco, ...)")
    d.add_argument("--full", action="store_true",
                   help="`make experiments`: both pushers on the square and the point pusher on the disk")  # fmt: skip
    d.add_argument("--models", default=None,
                   help="directory of point / line / point-disk .safetensors (default: the shipped ones)")  # fmt: skip
    d.add_argument("--laps", type=float, default=None, help="laps per run (default: 3; --full: 7)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--no-mujoco", action="store_true", help="only the built-in plant")
    d.set_defaults(func=_demo)

    o = sub.add_parser("openloop", help="open-loop plant demo (no feedback), first lobe of the 8-track")
    o.add_argument("--out", default="out/openloop", help="output directory")
    o.set_defaults(func=_openloop)

    lp = sub.add_parser("laps", help="closed-loop laps of the 8-track: metrics, plots, MCAP log (model §9)")
    lp.add_argument("--pusher", choices=["point", "line"], default=None, help="default: point")
    lp.add_argument("--controller", choices=["learned", "miqp", "fom", "stick"], default=None, help="default: learned")
    lp.add_argument("--slider", default=None, metavar="square|disk|tee|FILE",
                    help="square (model §1, default), disk (model §11, point pusher), tee or an outline file "
                         "(model §14, `pushpy shape`)")  # fmt: skip
    lp.add_argument("--face", type=int, default=None, help="a polygon's pushed face (default: the file's, else 0)")
    lp.add_argument("--mu-p", type=float, default=None,
                    help="the pusher's friction, controller and plant (default 0.3; 0: frictionless)")  # fmt: skip
    lp.add_argument(
        "--model",
        default=None,
        help="weights of the learned controller (default: the shipped pushpy/models/{pusher}.safetensors)",
    )
    lp.add_argument("--scenario", default=None, help="nominal (default), perturbed or mismatch")
    lp.add_argument("--scenario-file", default=None, help="JSON object with any of these options (e.g. plant_mu_p); "
                    "flags given on the command line win")  # fmt: skip
    lp.add_argument("--laps", type=float, default=None, help="laps of 37.7 s (default: 7; perturbed: 1)")
    lp.add_argument("--duration", type=float, default=None, help="simulated time [s] (overrides --laps)")
    lp.add_argument("--rate", type=float, default=None, help="control rate [Hz] (default: 250; miqp --search plain: 20)")
    lp.add_argument("--search", choices=["realtime", "plain"], default=None,
                    help="miqp: realtime (default: warm, the classifier's hint, a budget of 0.85 of the period) or plain "
                         "(the paper's search, to the certificate, 20 Hz)")  # fmt: skip
    lp.add_argument("--plant-mu-p", type=float, default=None, help="plant's pusher friction (mismatch default: 0.2)")
    lp.add_argument("--plant-c", type=float, default=None, help="scale of the plant's c (mismatch default: 1.1)")
    lp.add_argument("--noise", type=float, default=None, help="pose noise std, position [m]")
    lp.add_argument("--noise-theta", type=float, default=None, help="pose noise std, angle [rad] (default: noise / 0.045)")
    lp.add_argument("--latency", type=float, default=None, help="control latency [s]")
    lp.add_argument("--latency-periods", type=float, default=None, help="control latency [control periods]")
    lp.add_argument("--pushes", default=None, help='impulsive pushes "t:dx:dy:dtheta,..." [s, m, m, rad]')
    lp.add_argument("--seed", type=int, default=None, help="noise seed")
    lp.add_argument("--mpc", type=_json_object, default=None, metavar="JSON",
                    help="MPC settings (model §5; inline JSON or a file), e.g. '{\"q\": [30, 30, 1, 3000]}'")  # fmt: skip
    _plant_flags(lp)
    _mismatch_flag(lp)
    _sensing_flags(lp)
    lp.add_argument("--pusher-start-gap", type=float, default=None,
                    help="start with the pusher this far behind the face [m] (default: 0 builtin, 0.02 mujoco)")  # fmt: skip
    lp.add_argument("--video", default=None, metavar="PATH", help="MP4 of a MuJoCo run (offscreen, MUJOCO_GL=egl)")
    lp.add_argument("--out", default=None, help="output directory (default: out/{pusher}-{controller}-{scenario})")
    lp.add_argument("--json", action="store_true", help="print the metrics as JSON instead of a table")
    lp.add_argument("--no-mcap", action="store_true", help="do not write run.mcap")
    lp.add_argument("--quiet", action="store_true", help="no progress bar")
    lp.set_defaults(func=_laps)

    c = sub.add_parser("compare", help="every controller on one scenario, side by side")
    c.add_argument("--pusher", choices=["point", "line"], default="point")
    c.add_argument("--scenario", choices=["nominal", "perturbed", "mismatch"], default="nominal")
    c.add_argument("--laps", type=float, default=None, help="default: the scenario's (7; perturbed: 1)")
    c.add_argument("--rate", type=float, default=250.0, help="rate of learned, fom and stick [Hz]")
    c.add_argument("--miqp-rate", type=float, default=20.0, help="rate of the paper's plain MIQP (miqp-plain) [Hz]")
    c.add_argument("--out", default=None, help="output directory (default: out/compare-{pusher}-{scenario})")
    _batch_flags(c)
    c.set_defaults(func=_compare)

    sw = sub.add_parser("sweep", help="the mismatch sweep (mu_p, c, noise, latency), one row per case")
    sw.add_argument("--pusher", choices=["point", "line"], default="point")
    sw.add_argument("--controller", choices=["learned", "miqp", "fom", "stick"], default="learned")
    sw.add_argument("--laps", type=float, default=2.0, help="laps per case (default: 2)")
    sw.add_argument("--rate", type=float, default=None, help="control rate [Hz] (default: 250; miqp: 20)")
    sw.add_argument("--out", default=None, help="output directory (default: out/sweep-{pusher}-{controller})")
    _batch_flags(sw)
    sw.set_defaults(func=_sweep)

    g = sub.add_parser("dataset", help="label states with the exact hybrid MPC (model §7)")
    g.add_argument("--pusher", choices=["point", "line"], default="point")
    g.add_argument("--slider", choices=["square", "disk", "tee"], default="square", help="model §1 / §11 / §14")
    g.add_argument("--face", type=int, default=None, help="the polygon's pushed face (tee, --shape; default 0)")
    g.add_argument("--shape", default=None, metavar="FILE",
                   help="a polygon slider's outline file (JSON or TOML, `pushpy shape`), instead of --slider")  # fmt: skip
    g.add_argument("--n-train", type=int, default=None, help="default: the paper's size")
    g.add_argument("--n-val", type=int, default=None, help="default: the paper's size (line: half of n-train)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--shard-size", type=int, default=2000)
    g.add_argument("--no-symmetry", action="store_true",
                   help="do not mirror inputs on ccw lobes (polygons: always, the mirror does not hold)")  # fmt: skip
    g.add_argument("--mpc", type=_json_object, default=None, metavar="JSON",
                   help="labeller's MPC settings over the defaults, as for laps (recorded in the manifest)")  # fmt: skip
    g.add_argument("--slider-params", type=_json_object, default=None, metavar="JSON",
                   help='parameters over the named slider\'s, e.g. \'{"mass": 1.0}\'')  # fmt: skip
    g.add_argument("--pusher-params", type=_json_object, default=None, metavar="JSON",
                   help='pusher parameters over the paper\'s, e.g. \'{"mu_p": 0.25}\'')  # fmt: skip
    g.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    g.add_argument("--hint", default="auto", metavar="auto|none|PATH",
                   help="classifier each search starts from: fewer QPs, the same labels (default auto: "
                        "the shipped model of the pusher and slider, if any; recorded in the manifest)")  # fmt: skip
    g.add_argument("--ray", action="store_true", help="run on a local Ray cluster")
    g.add_argument("--ray-address", default=None, help="connect to this Ray cluster")
    g.add_argument("--quiet", action="store_true")
    g.add_argument("--out", required=True)
    g.set_defaults(func=_dataset)

    mm = sub.add_parser("modemap", help="first-segment mode over an error grid: exact search vs classifier")
    mm.add_argument("--pusher", choices=["point", "line"], default="point")
    mm.add_argument("--slider", choices=["square", "disk"], default="square")
    mm.add_argument(
        "--model", default=None, help="default: the shipped pushpy/models/{pusher}.safetensors (disk: point-disk)"
    )
    mm.add_argument("--t", type=float, default=None, help="time on the track (default: 3/4 of a lap)")
    mm.add_argument("--extent", type=float, default=0.03, help="half-width of the error grid [m]")
    mm.add_argument("--grid", type=int, default=25)
    mm.add_argument("--out", default="out")
    mm.set_defaults(func=_modemap)

    sh = sub.add_parser("shape", help="check a polygon slider's outline (model §14): limit surface, faces, what runs")
    sh.add_argument("outline", help="an outline file (JSON or TOML: vertices or pieces, mass, ...) or 'tee'")
    sh.add_argument("--face", type=int, default=None, help="the pushed face (default: the file's, else 0)")
    sh.add_argument("--pusher-radius", type=float, default=0.0, help="the point pusher's tip radius [m]")
    sh.add_argument("--line-width", type=float, default=0.03, help="the line pusher's width [m]")
    sh.add_argument("--json", action="store_true", help="print the report as JSON")
    sh.set_defaults(func=_shape)

    t = sub.add_parser("train", help="train the mode classifier on a dataset (or label one for a new outline first)")
    t.add_argument("--data", default=None,
                   help="a labelled dataset; without it, --shape or --slider tee labels OUT/dataset first")  # fmt: skip
    t.add_argument("--out", required=True)
    t.add_argument("--slider", choices=["square", "disk", "tee"], default=None,
                   help="check that the dataset is labelled for this slider (it records its own)")  # fmt: skip
    t.add_argument("--shape", default=None, metavar="FILE",
                   help="label OUT/dataset for this outline (model §14, `pushpy shape`) and train on it")  # fmt: skip
    t.add_argument("--face", type=int, default=None, help="the polygon's pushed face (default: the file's, else 0)")
    t.add_argument("--pusher", choices=["point", "line"], default="point", help="the pusher of a new dataset")
    t.add_argument("--n-train", type=int, default=None, help="new dataset's training samples (default 16000)")
    t.add_argument("--n-val", type=int, default=None, help="new dataset's validation samples (default 4000)")
    t.add_argument("--workers", type=int, default=None, help="labelling processes (default: all cores)")
    t.add_argument("--quiet", action="store_true", help="no progress bar while labelling")
    t.add_argument("--architecture", choices=["shared", "per_segment"], default="shared")
    t.add_argument("--epochs", type=int, default=300)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--regret-samples", type=int, default=2000)
    t.add_argument("--assume-settings", choices=["paper", "default"], default=None,
                   help="label settings of a dataset whose manifest records none (format 1)")  # fmt: skip
    t.set_defaults(func=_train)

    pt = sub.add_parser("pusht", help="the Push-T benchmark (gym-pusht, unmodified) with the goal-pose pusher (model §15)")
    pt.add_argument("--episodes", type=int, default=500, help="episodes, seeds FIRST .. FIRST + N - 1 (default 500)")
    pt.add_argument("--first-seed", type=int, default=0)
    pt.add_argument("--out", default="out/pusht")
    pt.add_argument("--executor", choices=["pool", "ray", "serial"], default="pool",
                    help="a local process pool (default), Ray, or this process")  # fmt: skip
    pt.add_argument("--workers", type=int, default=None, help="processes or Ray CPUs (default: all cores)")
    pt.add_argument("--address", default=None, help="a running Ray cluster's address (default: a local one)")
    pt.add_argument("--videos", type=int, default=3, help="MP4s of the first N successes (every failure has one)")
    pt.add_argument("--quiet", action="store_true", help="no progress bar")
    _planner_backend_flag(pt)
    pt.set_defaults(func=_pusht)

    gl = sub.add_parser("goal", help="goal poses on pushpy's plants: the T and the square from random starts (model §15)")
    gl.add_argument("--plant", choices=["builtin", "mujoco", "both"], default="both")
    gl.add_argument("--shape", choices=["tee", "square", "both"], default="both")
    gl.add_argument("--episodes", type=int, default=200, help="episodes per plant and shape (seeds FIRST ..)")
    gl.add_argument("--first-seed", type=int, default=0)
    gl.add_argument("--mu-p", type=float, default=0.3, help="finger-slider friction (plant and planner)")
    gl.add_argument("--rate", type=float, default=20.0, help="the planner's rate [Hz]")
    gl.add_argument("--noise", type=float, nargs=2, default=(0.0, 0.0), metavar=("POS", "ANGLE"),
                    help="std of the slider pose the planner is given [m, rad] (default exact)")  # fmt: skip
    gl.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    gl.add_argument("--out", default="out/goal")
    gl.add_argument("--quiet", action="store_true", help="no progress bar")
    gl.add_argument("--push-tracker", choices=["mpc", "reference"], default=None,
                    help="what drives the finger through a push: the sticking MPC on the pushed face or the "
                         "planner's reference (the robot layer's; default mpc)")  # fmt: skip
    gl.add_argument("--driver", choices=["robot", "planner"], default=None,
                    help="what runs an episode: pushpy.Robot at 250 Hz (the Rust planner) or the planner itself "
                         "at its rate (default: robot with the Rust backend, planner with the Python one)")  # fmt: skip
    _planner_backend_flag(gl)
    gl.set_defaults(func=_goal)

    _serve_parser(sub)
    _robot_sim_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except Exception as e:  # noqa: BLE001 - the CLI reports errors without a traceback
        from pushpy import PushError

        if isinstance(e, PushError | ValueError | OSError):
            print(f"pushpy {args.command}: error: {e}", file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        print(f"pushpy {args.command}: interrupted (no outputs of the unfinished run were written)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
