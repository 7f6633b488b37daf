"""Throughput of the DLS tracker: trajectory-steps per second, decoupled J5 against full J.

    python benchmarks/tracking.py [--max-batch 10000] [--steps 3001] [--repeats 3]

Batches of perturbed copies of the paper's rectilinear path (3,001 steps of 1 ms), float32 and
float64, Euler; the paper's decoupled method (J5 for q1..q4, analytic wrist) beside the
full-Jacobian baseline (`method="full"`, the 6x7 DLS of eq. 14), and the limit estimate of
`limit.py`: a fused elementwise kernel with the transcendental operations of one decoupled
step (counted from its jaxpr), run on `batch x steps` elements (at most 3,001,000) with the
step's 7 inputs and 19 outputs. `track` is called as a user calls it, outside `jit`. Medians
over the repeats; the first call (compile and run) is reported apart.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik import paper  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from common import compile_and_time, machine  # noqa: E402
from limit import limit_kernel, track_step_counts  # noqa: E402

BATCHES = (1, 10, 100, 1_000, 10_000)
LIMIT_ELEMENTS = 3_001_000
"""The limit kernel's throughput is flat beyond this many elements; larger would only cost
memory."""


def perturbed(n: int, dtype) -> ck.LinePath:
    """`n` copies of the rectilinear path, every end point and Euler angle moved by up to
    ±0.02 (m, rad), seeded."""
    rng = np.random.default_rng(0)
    p = paper.rectilinear().path
    fields = (p.p_start, p.p_end, p.euler_start, p.euler_end)
    moved = [np.asarray(x + rng.uniform(-0.02, 0.02, (n, 3)), dtype) for x in fields]
    return ck.LinePath(*moved, np.full(n, paper.DURATION, dtype))


def measure(
    batches=BATCHES,
    steps: int = 3001,
    dtypes=(np.float32, np.float64),
    repeats: int = 3,
    full: bool = True,
) -> list[dict]:
    """One row per (dtype, batch): trajectory-steps/s of the decoupled tracker, of the
    full-Jacobian one (None unless `full`) and of the limit kernel, and the first calls (s)."""
    robot = ck.PAPER_ARM
    kernel = jax.jit(limit_kernel(track_step_counts(robot), 7, 19))
    rng = np.random.default_rng(1)
    rows = []
    for dtype in dtypes:
        for n in batches:
            paths = perturbed(n, dtype)
            q0 = ck.ik(robot, paths.pose(dtype(0)), dtype(0)).q
            row = {"dtype": np.dtype(dtype).name, "batch": n, "steps": steps, "full": None}
            for method in ("decoupled", "full") if full else ("decoupled",):
                # the call as a user makes it (eager: the decoupled tracker of a large enough
                # batch runs in parallel parts on the CPU cores, `cobot_ik.core._batch`)
                fn = lambda p, q, m=method: ck.track(robot, p, q, steps=steps, method=m)  # noqa: E731
                reps = repeats if n * steps < 5e6 or method == "decoupled" else 1
                first, t = compile_and_time(fn, paths, q0, repeats=reps)
                row[method] = n * steps / t
                row[f"{method}_first_call_s"] = first
            elements = min(n * steps, LIMIT_ELEMENTS)
            x = jnp.asarray(rng.uniform(-1, 1, (elements, 7)), dtype)
            _, t_limit = compile_and_time(kernel, x, repeats=repeats)
            row["limit"] = elements / t_limit
            rows.append(row)
            print(table_row(row), flush=True)
    return rows


HEADER = (
    "| dtype | batch | decoupled M steps/s | limit M/s | limit / decoupled | full J M steps/s |"
    " decoupled / full | first call s |\n|---|---:|---:|---:|---:|---:|---:|---:|"
)


def table_row(r: dict) -> str:
    full = r["full"]
    full_rate = "-" if full is None else f"{full / 1e6:.3f}"
    speedup = "-" if full is None else f"{r['decoupled'] / full:.1f}x"
    return (
        f"| {r['dtype']} | {r['batch']:,} | {r['decoupled'] / 1e6:.3f} | {r['limit'] / 1e6:.3f}"
        f" | {r['limit'] / r['decoupled']:.1f} | {full_rate} | {speedup}"
        f" | {r['decoupled_first_call_s']:.1f} |"
    )


def table(rows: list[dict]) -> str:
    return "\n".join([HEADER, *map(table_row, rows)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-batch", type=int, default=10_000)
    parser.add_argument("--steps", type=int, default=3001)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(f"# DLS tracking throughput, paper arm, {args.steps} steps of 1 ms, Euler")
    print(f"# {machine()}")
    print("# M steps/s = millions of trajectory-steps per second (batch x steps / time), median")
    print("# limit = fused elementwise kernel with a step's transcendental operations (limit.py)")
    print()
    print(HEADER)
    measure([b for b in BATCHES if b <= args.max_batch], args.steps, repeats=args.repeats)


if __name__ == "__main__":
    main()
