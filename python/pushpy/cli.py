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
        rows[kind + " (offset 20 mm, 0.1 rad)"] = openloop.run(
            kind, out / "offset", offset=(0.0, 0.02, 0.1, 0.0)
        )
    print("open-loop plant demo (no feedback), first lobe of the 8-track")
    print(f"{'case':<36} {'final error [mm]':>17} {'max error [mm]':>15}")
    for k, r in rows.items():
        print(f"{k:<36} {1e3 * r['final_position_error_m']:>17.3f} {1e3 * r['max_position_error_m']:>15.3f}")
    (out / "openloop.json").write_text(json.dumps(rows, indent=2))
    print(f"plots in {out}/")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pushpy", description="Real-time hybrid MPC for planar pushing")
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("demo", help="the demo run of `make demo`")
    d.add_argument("--out", default="out", help="output directory")
    d.set_defaults(func=_demo)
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
