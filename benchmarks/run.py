"""The benchmark suite: analytic IK, tracking, swivel choice, memory, latency, against references.

    python benchmarks/run.py [--quick] [--skip-memory] [--skip-latency] [--out DIR]  (make bench)

Runs, in one process (memory cases and latency's first calls in processes of their own):
- `analytic_ik.measure`: ik, ik_all, fk, the vectorised NumPy IK and the limit kernel, paper arm,
  float32 and float64, batches 1 to 10^6;
- `tracking.measure`: the decoupled and full-Jacobian trackers and the limit kernel, float32
  and float64, 1 to 10^4 paths of 3,001 steps;
- the swivel choice on the iiwa 14 (`optimize_swivel`, `feasible_swivel`, `solve`);
- `retime.measure`: 1,000 spline paths retimed in one call and one at a time, against toppra
  on 40 of them in the same run (where toppra is installed: the dev extras);
- `memory.measure`: peak resident memory, one call against streamed `solve_in_chunks`;
- `latency.measure`: one pose a call: first calls in fresh processes (new machine, second
  process on the program cache), steady calls, and the kernels of the compiled programs;
and writes, in `--out`: `results.json` (the machine, versions, date and commit, and every row),
`results.md` (the same as markdown tables, with the peers' table of `peers.json` when
`benchmarks/peers.py` has written one) and `throughput.png` (throughput against batch size,
with the references). `--quick` is a smoke run with small sizes (minutes), not for quoting;
`--only-memory` reruns the memory cases into an existing `results.json`, `--only-latency` the
latency cases, `--only-swivel` the swivel cases and `--only-retime` the retiming cases (each
table keeps the machine and commit of its own run).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import analytic_ik  # noqa: E402
import latency  # noqa: E402
import memory  # noqa: E402
import retime  # noqa: E402
import tracking  # noqa: E402
from common import machine_info, random_q  # noqa: E402
from limit import ik_counts, track_step_counts  # noqa: E402


def swivel_rows(n_optimize: int, n_solve: int, repeats: int, singles: int) -> list[dict]:
    """Poses/s of the swivel choice on the iiwa 14, float64 (compilation excluded), each beside
    `ik` at the same batch in the same run: the repeats interleave all the cases, so that the
    ratio `ik / this` (the `ik` calls' worth per pose) is measured under one load. Then the
    median of `singles` one-pose calls of `ik` and of each `solve` mode, interleaved likewise."""
    robot = ck.IIWA14
    q = random_q(robot, max(n_optimize, n_solve), seed=1)
    T = jnp.asarray(ck.fk(robot, q))
    seeds = jnp.asarray(q + np.random.default_rng(2).normal(0.0, 0.3, q.shape))  # noise, rad
    Tn, To = T[:n_solve], T[:n_optimize]
    nearest = ck.objectives.Nearest(seeds[:n_solve])
    cases = [
        ("ik (one swivel angle, branch 0)", Tn, lambda: ck.ik(robot, Tn, 0.3, 0)),
        ("solve (limit_cost, 8 branches, global)", Tn, lambda: ck.solve(robot, Tn)),
        ("solve (Nearest, seeds q + N(0, 0.3))", Tn, lambda: ck.solve(robot, Tn, nearest)),
        ("solve (objective=None, widest interval)", Tn, lambda: ck.solve(robot, Tn, None)),
        ("feasible_swivel (one branch)", Tn, lambda: ck.feasible_swivel(robot, Tn)),
        ("ik (one swivel angle, branch 0) ", To, lambda: ck.ik(robot, To, 0.3, 0)),
        ("optimize_swivel (limit_cost, branch 0)", To, lambda: ck.optimize_swivel(robot, To)),
    ]
    first = []
    for _, _, fn in cases:
        start = time.perf_counter()
        jax.block_until_ready(fn())
        first.append(time.perf_counter() - start)
    times = [[] for _ in cases]
    for _ in range(repeats):
        for i, (_, _, fn) in enumerate(cases):
            start = time.perf_counter()
            jax.block_until_ready(fn())
            times[i].append(time.perf_counter() - start)
    rows = []
    for (name, T_, _), t0, ts in zip(cases, first, times, strict=True):
        reference = times[0] if T_ is Tn else times[5]
        rows.append(
            {
                "operation": name.strip(),
                "batch": int(T_.shape[0]),
                "per_s": T_.shape[0] / float(np.median(ts)),
                "ik_calls_per_pose": float(np.median(ts) / np.median(reference)),
                "first_call_s": t0,
            }
        )
    one = {
        "ik": lambda i: ck.ik(robot, T[i], 0.3, 0),
        "solve": lambda i: ck.solve(robot, T[i]),
        "solve (Nearest)": lambda i: ck.solve(robot, T[i], ck.objectives.Nearest(seeds[i])),
        "solve (objective=None)": lambda i: ck.solve(robot, T[i], None),
    }
    # Interleaved too, so that a burst of load on the shared machine hits every mode alike.
    for fn in one.values():
        jax.block_until_ready(fn(0))
    ts = {name: [] for name in one}
    for i in range(singles):
        for name, fn in one.items():
            start = time.perf_counter()
            jax.block_until_ready(fn(i))
            ts[name].append(time.perf_counter() - start)
    single = {name: float(np.median(t)) for name, t in ts.items()}
    for row in rows:
        row["one_pose_us"] = None
    for name, seconds in single.items():
        rows.append(
            {
                "operation": f"{name}, one pose (median of {singles} calls)",
                "batch": 1,
                "per_s": 1 / seconds,
                "ik_calls_per_pose": seconds / single["ik"],
                "first_call_s": None,
                "one_pose_us": seconds * 1e6,
            }
        )
    return rows


def _swivel(quick: bool) -> list[dict]:
    rows = swivel_rows(
        200 if quick else 5000, 200 if quick else 10_000, 2 if quick else 7, 20 if quick else 200
    )
    print(swivel_table(rows), flush=True)
    return rows


def _latency(quick: bool) -> dict:
    report = latency.measure(quick)
    print(latency.markdown(report), flush=True)
    return report


def swivel_table(rows: list[dict]) -> str:
    lines = [
        "| operation (iiwa 14, float64) | batch | poses/s | ik calls' worth per pose (same run)"
        " | first call s |",
        "|---|---:|---:|---:|---:|",
    ]
    for r in rows:
        first = "" if r.get("first_call_s") is None else f"{r['first_call_s']:.1f}"
        ratio = r.get("ik_calls_per_pose")
        ratio = "" if ratio is None else f"{ratio:.1f}"
        lines.append(
            f"| {r['operation']} | {r['batch']:,} | {r['per_s']:,.0f} | {ratio} | {first} |"
        )
    return "\n".join(lines)


def headline(results: dict) -> dict:
    """The ratios the README quotes: at the largest float64 batch, limit / measured."""
    ik = max(
        (r for r in results["analytic_ik"] if r["dtype"] == "float64"), key=lambda r: r["batch"]
    )
    track = max(
        (r for r in results["tracking"] if r["dtype"] == "float64"), key=lambda r: r["decoupled"]
    )
    return {
        "ik_batch": ik["batch"],
        "ik_per_s": ik["ik"],
        "ik_limit_per_s": ik["limit"],
        "ik_limit_ratio": ik["limit"] / ik["ik"],
        "ik_numpy_speedup": None if ik["numpy_ik"] is None else ik["ik"] / ik["numpy_ik"],
        "track_batch": track["batch"],
        "track_steps_per_s": track["decoupled"],
        "track_limit_per_s": track["limit"],
        "track_limit_ratio": track["limit"] / track["decoupled"],
    }


def _rerun_note(m: dict | None) -> list[str]:
    """A line naming the run of a table measured apart from the rest (`--only-swivel`)."""
    if not m:
        return []
    return [
        f"Measured in a run of its own (`--only-swivel`), on {m['cpu']} ({m['cores']} cores):"
        f" commit {m['commit']}; {m['date']}.",
        "",
    ]


def markdown(results: dict) -> str:
    m, h = results["machine"], results["headline"]
    versions = ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    parts = [
        "# cobot-ik benchmarks",
        "",
        f"{m['cpu']}, {m['cores']} cores, {m['memory_gib']:.0f} GiB; {m['platform']};"
        f" python {m['python']}; {versions}; commit {m['commit']}; {m['date']}."
        f"{' QUICK RUN (small sizes): not for quoting.' if results['quick'] else ''}",
        "",
        "Rates are medians over repeats, compilation apart. The limit is a fused elementwise"
        " kernel with the stage's transcendental operations, counted from its jaxpr"
        f" (`limit.py`): ik {results['counts']['ik']}, one tracker step"
        f" {results['counts']['track_step']}.",
        "",
        f"**Headline (float64):** ik at batch {h['ik_batch']:,}: {h['ik_per_s'] / 1e6:.2f} M"
        f" poses/s, the limit {h['ik_limit_per_s'] / 1e6:.2f} M/s, **limit / ik ="
        f" {h['ik_limit_ratio']:.2f}**; tracking at {h['track_batch']:,} paths:"
        f" {h['track_steps_per_s'] / 1e6:.2f} M steps/s, the limit"
        f" {h['track_limit_per_s'] / 1e6:.2f} M/s, **limit / tracking ="
        f" {h['track_limit_ratio']:.1f}**.",
        "",
        "## Analytic IK (paper arm)",
        "",
        analytic_ik.table(results["analytic_ik"]),
        "",
        "## Tracking (paper's rectilinear path, perturbed; 3,001 steps, Euler)",
        "",
        tracking.table(results["tracking"]),
        "",
        "## Swivel choice",
        "",
        *_rerun_note(results.get("swivel_machine")),
        swivel_table(results["swivel"]),
    ]
    if results.get("retiming"):
        parts += ["", retime.markdown(results["retiming"])]
    if results.get("memory"):
        parts += ["", "## Peak resident memory", "", memory.table(results["memory"])]
    if results.get("latency"):
        parts += ["", "## Latency (one question at a time)", ""]
        parts += [latency.markdown(results["latency"])]
    if results.get("peers") and "table" in results["peers"]:
        peers = results["peers"]
        parts += ["", "## Peers (`peers.py`, its own run)", ""]
        parts += [f"On {peers['machine']}.", ""] if peers.get("machine") else []
        parts += [peers["table"]]
    return "\n".join(parts) + "\n"


def plot(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for dtype, style in (("float64", "-"), ("float32", ":")):
        rows = [r for r in results["analytic_ik"] if r["dtype"] == dtype]
        n = [r["batch"] for r in rows]
        a.loglog(n, [r["ik"] for r in rows], "C0" + style, marker="o", label=f"ik {dtype}")
        a.loglog(n, [r["limit"] for r in rows], "C3" + style, label=f"limit {dtype}")
        if rows and rows[0]["numpy_ik"] is not None:
            a.loglog(n, [r["numpy_ik"] for r in rows], "C2" + style, label=f"NumPy {dtype}")
        rows = [r for r in results["tracking"] if r["dtype"] == dtype]
        n = [r["batch"] for r in rows]
        b.loglog(
            n, [r["decoupled"] for r in rows], "C0" + style, marker="o", label=f"decoupled {dtype}"
        )
        if rows and rows[0]["full"] is not None:
            b.loglog(n, [r["full"] for r in rows], "C1" + style, label=f"full J {dtype}")
        b.loglog(n, [r["limit"] for r in rows], "C3" + style, label=f"limit {dtype}")
    a.set(xlabel="batch (poses)", ylabel="poses / s", title="analytic IK")
    b.set(xlabel="batch (paths of 3,001 steps)", ylabel="trajectory-steps / s", title="tracking")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{results['machine']['cpu']}, {results['machine']['cores']} cores", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _peers(path: str) -> dict | None:
    if not os.path.exists(path):
        return None
    with open(path) as f:
        return json.load(f)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke run")
    parser.add_argument("--skip-memory", action="store_true")
    parser.add_argument("--skip-latency", action="store_true")
    parser.add_argument("--out", default=HERE, help="folder for results.json/.md and the plot")
    parser.add_argument(
        "--only-memory", action="store_true", help="rerun the memory cases into results.json"
    )
    parser.add_argument(
        "--only-latency", action="store_true", help="rerun the latency cases into results.json"
    )
    parser.add_argument(
        "--only-swivel",
        action="store_true",
        help="rerun the swivel cases (with their ik reference) into results.json",
    )
    parser.add_argument(
        "--only-retime", action="store_true", help="rerun the retiming cases into results.json"
    )
    args = parser.parse_args()
    q = args.quick
    if args.only_memory:
        with open(os.path.join(args.out, "results.json")) as f:
            results = json.load(f)
        results["memory"] = memory.measure(q)
        print(memory.table(results["memory"]), flush=True)
        write(results, args.out)
        return
    if args.only_latency:
        with open(os.path.join(args.out, "results.json")) as f:
            results = json.load(f)
        results["latency"] = _latency(q)
        write(results, args.out)
        return
    if args.only_swivel:
        with open(os.path.join(args.out, "results.json")) as f:
            results = json.load(f)
        results["swivel_machine"] = machine_info()
        results["swivel"] = _swivel(q)
        write(results, args.out)
        return
    if args.only_retime:
        with open(os.path.join(args.out, "results.json")) as f:
            results = json.load(f)
        results["retiming"] = retime.measure(100 if q else 1000, 5 if q else 40)
        print(retime.markdown(results["retiming"]), flush=True)
        write(results, args.out)
        return
    results = {"machine": machine_info(), "quick": q}
    results["counts"] = {"ik": ik_counts(ck.PAPER_ARM), "track_step": track_step_counts()}
    print("## analytic IK\n" + analytic_ik.HEADER, flush=True)
    batches = analytic_ik.BATCHES[: 4 if q else None]
    results["analytic_ik"] = analytic_ik.measure(batches=batches, repeats=2 if q else 7)
    print("## tracking\n" + tracking.HEADER, flush=True)
    batches = tracking.BATCHES[: 2 if q else None]
    results["tracking"] = tracking.measure(batches, 301 if q else 3001, repeats=2 if q else 3)
    print("## swivel", flush=True)
    results["swivel"] = _swivel(q)
    print("## retiming", flush=True)
    results["retiming"] = retime.measure(100 if q else 1000, 5 if q else 40)
    print(retime.markdown(results["retiming"]), flush=True)
    if not args.skip_memory:
        print("## memory", flush=True)
        results["memory"] = memory.measure(q)
        print(memory.table(results["memory"]), flush=True)
    if not args.skip_latency:
        results["latency"] = _latency(q)
    results["headline"] = headline(results)
    write(results, args.out)


def write(results: dict, out: str) -> None:
    """`results.json`, `results.md` (with the peers' table of `peers.json`, when there is one)
    and `throughput.png` in `out`."""
    results["peers"] = _peers(os.path.join(HERE, "peers.json"))
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(
            results, f, indent=2, default=lambda x: x.item() if hasattr(x, "item") else str(x)
        )
    with open(os.path.join(out, "results.md"), "w") as f:
        f.write(markdown(results))
    plot(results, os.path.join(out, "throughput.png"))
    print(f"wrote results.json, results.md and throughput.png in {out}")


if __name__ == "__main__":
    main()
