"""Throughput of the analytic IK, all eight branches, and FK, against NumPy and the limit.

    python benchmarks/analytic_ik.py [--max-batch 1000000] [--repeats 7] [--robot paper]

Prints poses (or configurations) per second for batch sizes 1 to 10^6, float32 and float64,
with the compile time apart, beside two references measured in the same run: the NumPy
implementation of the same equations (`numpy_ik.py`, paper arm only), and the limit estimate of
`limit.py` (a fused elementwise kernel with the transcendental operations of `ik`, counted from
its jaxpr). Medians over the repeats.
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

sys.path.insert(0, os.path.dirname(__file__))
from common import compile_and_time, machine, median_time  # noqa: E402
from limit import ik_counts, limit_kernel  # noqa: E402
from numpy_ik import ik_numpy  # noqa: E402

BATCHES = (1, 10, 100, 1_000, 10_000, 100_000, 1_000_000)
ROBOTS = {"paper": ck.PAPER_ARM, "iiwa14": ck.IIWA14}


def _check_numpy(ik_q, ref, dtype) -> None:
    # Same equations, so the same answers, to rounding amplified near singularities.
    diff = np.asarray(ik_q, np.float64) - ref
    diff = np.abs((diff + np.pi) % (2 * np.pi) - np.pi).max(axis=-1)
    if dtype == np.float64:
        assert np.quantile(diff, 0.999) < 1e-9, "NumPy reference differs"
    else:
        assert np.median(diff) < 1e-5, "NumPy reference differs"


def measure(
    robot: ck.Robot = ck.PAPER_ARM,
    batches=BATCHES,
    dtypes=(np.float32, np.float64),
    repeats: int = 7,
    numpy_reference: bool = True,
) -> list[dict]:
    """One row per (dtype, batch): rates in poses/s (`ik`, `ik_all`, `fk`, `numpy_ik`, `limit`),
    `ik` latency (s) and its first call (s, with compilation)."""
    rng = np.random.default_rng(0)
    d = [float(getattr(robot, k)) for k in ("d1", "d3", "d5", "d7")]
    kernel = jax.jit(limit_kernel(ik_counts(robot), 16, 7))
    numpy_reference = numpy_reference and robot.name == "paper"
    rows = []
    for dtype in dtypes:
        ik = jax.jit(lambda T, s: ck.ik(robot, T, s))
        ik_all = jax.jit(lambda T, s: ck.ik_all(robot, T, s))
        fk = jax.jit(lambda q: ck.fk(robot, q))
        for n in batches:
            q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (n, 7)).astype(dtype)
            qj = jnp.asarray(q)
            T = fk(qj)
            swivel = ck.swivel_of(robot, qj)
            reps = repeats if n >= 1000 else 5 * repeats
            first_ik, t_ik = compile_and_time(ik, T, swivel, repeats=reps)
            _, t_all = compile_and_time(ik_all, T, swivel, repeats=reps)
            _, t_fk = compile_and_time(fk, qj, repeats=reps)
            _, t_limit = compile_and_time(kernel, T, repeats=reps)
            row = {
                "dtype": np.dtype(dtype).name,
                "batch": n,
                "ik": n / t_ik,
                "ik_all": n / t_all,
                "fk": n / t_fk,
                "limit": n / t_limit,
                "numpy_ik": None,
                "ik_latency_s": t_ik,
                "ik_first_call_s": first_ik,
            }
            if numpy_reference:
                Tn, sn = np.asarray(T), np.asarray(swivel)
                _check_numpy(ik(T, swivel).q, ik_numpy(*d, Tn, sn), dtype)
                t_np = median_time(
                    lambda T, s: ik_numpy(*d, T, s), Tn, sn, repeats=max(3, reps // 2)
                )
                row["numpy_ik"] = n / t_np
            rows.append(row)
            print(table_row(row), flush=True)
    return rows


HEADER = (
    "| dtype | batch | ik M/s | limit M/s | limit / ik | ik_all M/s | fk M/s | numpy ik M/s |"
    " ik / numpy | ik latency µs | first call s |\n"
    "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
)


def table_row(r: dict) -> str:
    numpy = r["numpy_ik"]
    numpy_rate = "-" if numpy is None else f"{numpy / 1e6:.3f}"
    speedup = "-" if numpy is None else f"{r['ik'] / numpy:.1f}x"
    return (
        f"| {r['dtype']} | {r['batch']:,} | {r['ik'] / 1e6:.3f} | {r['limit'] / 1e6:.3f}"
        f" | {r['limit'] / r['ik']:.2f} | {r['ik_all'] / 1e6:.3f} | {r['fk'] / 1e6:.3f}"
        f" | {numpy_rate} | {speedup}"
        f" | {r['ik_latency_s'] * 1e6:.0f} | {r['ik_first_call_s']:.2f} |"
    )


def table(rows: list[dict]) -> str:
    return "\n".join([HEADER, *map(table_row, rows)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-batch", type=int, default=10**6)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--robot", default="paper", choices=sorted(ROBOTS))
    args = parser.parse_args()
    robot = ROBOTS[args.robot]
    print(f"# analytic IK throughput, {robot.name} arm")
    print(f"# {machine()}")
    print("# M/s = millions of poses (configurations for fk) per second, median; first call in s")
    print("# limit = fused elementwise kernel with ik's transcendental operations (limit.py)")
    print()
    print(HEADER)
    measure(robot, [b for b in BATCHES if b <= args.max_batch], repeats=args.repeats)


if __name__ == "__main__":
    main()
