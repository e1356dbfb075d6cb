"""Work-precision of the rotating drum's steady profile: error of z0(0) against wall
time for the Lie and Strang sub-steps over dx and the sub-step safety factor, and
SciPy's BDF on the same semi-discretisation (the scene ``work-precision-drum``).

    python scripts/studies/work_precision_drum.py [--quick] [--out DIR]
"""

import argparse
from pathlib import Path

from pde_granular.scenes import RunContext, run_scene


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("out/work_precision_drum"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    res = run_scene("work-precision-drum", ctx=RunContext(outdir=args.out), quick=args.quick)
    print(f"{'scheme':16s} {'solver':34s} {'resolution':22s} {'wall s':>8s} {'error':>9s}")
    for r in res["work_precision"]:
        print(
            f"{r['scheme']:16s} {r['solver']:34s} {r['resolution']:22s} "
            f"{r['wall_s']:8.3f} {r['error']:9.3g}  (time part {r['error_time']:.3g})"
        )
    print("reference:", res["work_precision"][0]["reference"])
    return res


if __name__ == "__main__":
    main()
