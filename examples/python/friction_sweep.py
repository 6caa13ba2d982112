"""Fingertip friction against rotation on three objects, from Python.

Sweeps the design parameter ``tip_friction`` over its range on the cube, the cylinder and the prism, runs the
same seeds at every value (so the values are compared on the same episodes), and plots the mean rotation about
the vertical axis with its 95 % t-interval over the seeds. Uses only the public API of the ``dexco`` package.

    python examples/python/friction_sweep.py --out docs/python-friction.png

It is CPU work: values × objects × seeds episodes of ``--steps`` control steps (the defaults: 4 × 3 × 4
episodes of 2 s simulated time: 15 minutes on two busy cores). The numbers behind the figure go beside it as
JSON, with the evaluator and the commit that made them; ``--replot FILE.json`` draws them again.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import subprocess

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import dexco  # noqa: E402

#: Two-sided 95 % quantiles of Student's t by degrees of freedom (1–10); beyond, the normal's.
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228]


def interval(values: list[float]) -> tuple[float, float]:
    """Mean and the half-width of its 95 % t-interval."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, float("nan")
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    t = T95[n - 2] if n - 2 < len(T95) else 1.96
    return mean, t * sd / math.sqrt(n)


def commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def sweep(args) -> dict:
    """Runs the episodes: every value on every object with the same seeds."""
    raw = []
    for value in args.values:
        ev = dexco.evaluate(dexco.Design(tip_friction=value), args.objects, args.seeds, args.steps, record=False)
        for o in args.objects:
            turned = [e["rotation_z_rad"] for e in ev.report["episodes"] if e["object"] == o]
            raw.append({"tip_friction": value, "object": o, "rotation_z_rad": turned})
            print(f"tip_friction {value}, {o}: mean {interval(turned)[0]:+.2f} rad")
    provenance = (
        f"dexco {dexco.__version__} @ {commit()}, default evaluator, MPPI; "
        f"mean and 95 % t-interval over seeds 0–{args.seeds - 1}"
    )
    return {
        "provenance": provenance,
        "evaluator": "default",
        "controller": "mppi",
        "steps": args.steps,
        "seeds": list(range(args.seeds)),
        "episodes": raw,
    }


def plot(results: dict, out: pathlib.Path) -> None:
    """Mean rotation with its interval against the friction, one line per object."""
    objects = list(dict.fromkeys(r["object"] for r in results["episodes"]))
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=120)
    for k, o in enumerate(objects):
        mine = [r for r in results["episodes"] if r["object"] == o]
        # Objects side by side at each value, so that their intervals do not hide one another.
        x = [r["tip_friction"] + (k - (len(objects) - 1) / 2) * 0.012 for r in mine]
        stats = [interval(r["rotation_z_rad"]) for r in mine]
        ax.errorbar(x, [m for m, _ in stats], yerr=[h for _, h in stats], marker="o", capsize=4, label=o)
    ax.axhline(0.0, color="0.6", linewidth=0.8)
    ax.set_xlabel("fingertip friction (tip_friction)")
    ax.set_ylabel("rotation about z (rad)")
    seconds = results["steps"] * 0.02
    ax.set_title(f"Rotation in {seconds:g} s against fingertip friction ({len(results['seeds'])} seeds per point)")
    ax.legend(title="object", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.text(0.01, 0.01, results["provenance"], fontsize=7, color="0.4")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--values", type=float, nargs="+", default=[0.2, 0.4, 0.6, 0.85])
    p.add_argument("--objects", nargs="+", default=["cube", "cylinder", "prism"])
    p.add_argument("--seeds", type=int, default=4, help="episodes per object and value (seeds 0 … n−1)")
    p.add_argument("--steps", type=int, default=100, help="control steps per episode (0.02 s each)")
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("python-friction.png"))
    p.add_argument("--replot", type=pathlib.Path, metavar="FILE.json", help="draw the numbers a sweep saved, without running it")
    args = p.parse_args()
    if args.replot:
        plot(json.loads(args.replot.read_text()), args.out)
        print(f"wrote {args.out}")
        return
    results = sweep(args)
    plot(results, args.out)
    args.out.with_suffix(".json").write_text(json.dumps(results, indent=1))
    print(f"wrote {args.out} and {args.out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
