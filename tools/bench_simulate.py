"""Time ``simulate_session`` (the figure in docs/simulate.md).

    .venv/bin/python tools/bench_simulate.py                       # 640x480, 20 + 20 pairs, 2 workers
    .venv/bin/python tools/bench_simulate.py --size 4000x3000 --pairs 1 --calib-views 0 --workers 1

Prints one JSON object: wall seconds, CPU seconds (this process + workers), peak RSS, and the
1-minute load average before and after (the machine may be shared: say so with the figure).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from dcdp_capture.config import config_from_dict
from dcdp_capture.session import Session
from dcdp_capture.sim import SimRigConfig, simulate_session


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--pairs", type=int, default=20)
    ap.add_argument("--calib-views", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.lower().split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        session = Session.create(Path(tmp) / "bench", config_from_dict({"board": {"cols": 9, "rows": 6, "square_mm": 25.0}}))
        load_before = os.getloadavg()[0]
        t0, c0 = time.perf_counter(), os.times()
        summary = simulate_session(session, pairs=args.pairs, calib_views=args.calib_views,
                                   rig_config=SimRigConfig(size=(w, h), seed=args.seed), workers=args.workers)
        wall, c1 = time.perf_counter() - t0, os.times()
    cpu = (c1.user - c0.user) + (c1.system - c0.system) + (c1.children_user - c0.children_user) + (
        c1.children_system - c0.children_system)
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
    print(json.dumps({"size": [w, h], "scene_pairs": args.pairs, "calib_views": args.calib_views,
                      "workers": args.workers, "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                      "peak_rss_mb": round(peak / 1024), "load_avg_1min_before": load_before,
                      "load_avg_1min_after": os.getloadavg()[0], "cores": os.cpu_count(),
                      "rendered": summary["rendered"]}, indent=2))


if __name__ == "__main__":
    main()
