"""The ``pushpy`` command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _demo(args: argparse.Namespace) -> int:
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
    (out / "openloop.json").write_text(json.dumps(rows, indent=2))
    print(f"plots in {out}/")
    return 0


def _dataset(args: argparse.Namespace) -> int:
    from trainer import dataset as ds

    defaults = ds.DatasetConfig(pusher=args.pusher)
    n_train = args.n_train if args.n_train is not None else (117_630 if args.pusher == "point" else 79_410)
    n_val = args.n_val if args.n_val is not None else (58_815 if args.pusher == "point" else n_train // 2)
    cfg = ds.DatasetConfig(pusher=args.pusher, n_train=n_train, n_val=n_val, seed=args.seed,
                           shard_size=args.shard_size, symmetry=not args.no_symmetry,
                           radius=defaults.radius, speed=defaults.speed)  # fmt: skip
    executor = "ray" if (args.ray or args.ray_address) else "pool"
    m = ds.generate(cfg, args.out, executor=executor, workers=args.workers, ray_address=args.ray_address,
                    progress=not args.quiet)  # fmt: skip
    print(json.dumps({"out": args.out, "complete": m["complete"], "digest": m["digest"], "counts": m["counts"]}))
    return 0


def _train(args: argparse.Namespace) -> int:
    from trainer.train import TrainConfig, train

    cfg = TrainConfig(architecture=args.architecture, epochs=args.epochs, seed=args.seed,
                      regret_samples=args.regret_samples)  # fmt: skip
    report = train(args.data, args.out, cfg)
    acc = report["segment_accuracy"]
    print("segment accuracy: " + " ".join(f"{a:.3f}" for a in acc))
    print(f"schedule accuracy: {report['schedule_accuracy']:.3f}")
    r = report["regret"]
    print(f"cost regret: median {100 * r['median']:.3f} %, p95 {100 * r['p95']:.3f} %, infeasible {r['infeasible']}")
    print(f"wrote {args.out}/model.safetensors and report.json")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pushpy", description="Real-time hybrid MPC for planar pushing")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the demo run of `make demo`")
    d.add_argument("--out", default="out", help="output directory")
    d.set_defaults(func=_demo)

    g = sub.add_parser("dataset", help="label states with the exact hybrid MPC (SPEC §7)")
    g.add_argument("--pusher", choices=["point", "line"], default="point")
    g.add_argument("--n-train", type=int, default=None, help="default: the paper's size")
    g.add_argument("--n-val", type=int, default=None, help="default: the paper's size (line: half of n-train)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--shard-size", type=int, default=2000)
    g.add_argument("--no-symmetry", action="store_true", help="do not mirror inputs on ccw lobes")
    g.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    g.add_argument("--ray", action="store_true", help="run on a local Ray cluster")
    g.add_argument("--ray-address", default=None, help="connect to this Ray cluster")
    g.add_argument("--quiet", action="store_true")
    g.add_argument("--out", required=True)
    g.set_defaults(func=_dataset)

    t = sub.add_parser("train", help="train the mode classifier on a dataset")
    t.add_argument("--data", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--architecture", choices=["shared", "per_segment"], default="shared")
    t.add_argument("--epochs", type=int, default=300)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--regret-samples", type=int, default=2000)
    t.set_defaults(func=_train)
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


if __name__ == "__main__":
    sys.exit(main())
