"""What calling ``dexco.evaluate`` from Python costs over the ``dexco evaluate`` command line, on the same episodes.

Runs, alternately, the CLI (``dexco evaluate ... --out FILE``, timed from process start to exit) and
``dexco.evaluate`` with the same design, objects, seeds and settings (timed around the call, trajectories
recorded as by default), ``--repeats`` times each, and prints the median wall times and the overhead, and the
same for the episodes' own wall time (their ``wall_s``, which leaves out process start and scene building). The same
episodes means the same work: one episode after the other as the CLI runs them (``workers=1``), each with the
CLI's rollout threads (all cores). It also checks that both gave the same metrics.

    python python/benchmarks/overhead.py --dexco target/release/dexco
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import dexco


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dexco", default="target/release/dexco", help="the dexco binary")
    p.add_argument("--object", default="cube")
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="as for dexco evaluate")
    args = p.parse_args()

    threads = len(os.sched_getaffinity(0))
    settings = dict(kv.split("=", 1) for kv in args.set)
    settings.setdefault("threads", str(threads))
    cli_args = [args.dexco, "evaluate", "--object", args.object, "--episodes", str(args.episodes)]
    cli_args += ["--set", f"episode.steps={args.steps}"]
    for k, v in settings.items():
        cli_args += ["--set", f"{k}={v}"]

    cli_s, py_s, cli_ep, py_ep = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "cli.json")

        def run_cli() -> dict:
            t = time.perf_counter()
            subprocess.run([*cli_args, "--out", out], check=True, capture_output=True)
            cli_s.append(time.perf_counter() - t)
            cli = json.loads(open(out).read())
            cli_ep.append(sum(e["wall_s"] for e in cli["episodes"]))
            os.remove(out)
            return cli

        def run_python():
            t = time.perf_counter()
            ev = dexco.evaluate(
                None, args.object, args.episodes, args.steps, settings=settings, workers=1, progress=False
            )
            py_s.append(time.perf_counter() - t)
            py_ep.append(sum(e["wall_s"] for e in ev.report["episodes"]))
            return ev

        for r in range(args.repeats):
            # Alternating which goes first, so that a drift in the machine's load favours neither.
            if r % 2 == 0:
                cli, ev = run_cli(), run_python()
            else:
                ev, cli = run_python(), run_cli()
            same = all(
                {k: v for k, v in a.items() if k != "wall_s"} == {k: v for k, v in b.items() if k != "wall_s"}
                for a, b in zip(ev.report["episodes"], cli["episodes"])
            )
            if not same:
                raise SystemExit("the Python and CLI metrics differ")

    c, q = statistics.median(cli_s), statistics.median(py_s)
    print(f"episodes: {args.episodes} × {args.steps} control steps on {args.object}, settings {settings}")
    print("CLI    s: " + " ".join(f"{x:.3f}" for x in cli_s) + f"   median {c:.3f}")
    print("Python s: " + " ".join(f"{x:.3f}" for x in py_s) + f"   median {q:.3f}")
    print(f"Python − CLI: {q - c:+.3f} s ({100 * (q - c) / c:+.2f} % of the CLI's median); metrics identical")
    ratios = sorted(100 * (b / a - 1) for a, b in zip(cli_s, py_s))
    print("per repeat, Python / CLI − 1: " + " ".join(f"{x:+.2f} %" for x in ratios) + f"   median {statistics.median(ratios):+.2f} %")
    ce, qe = statistics.median(cli_ep), statistics.median(py_ep)
    print(
        f"episodes' own wall time (sum of wall_s), median: CLI {ce:.3f} s, Python {qe:.3f} s "
        f"({100 * (qe - ce) / ce:+.2f} %)"
    )


if __name__ == "__main__":
    main()
