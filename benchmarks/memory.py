"""Peak resident memory of big batches: one call against `solve_in_chunks`, streamed.

    python benchmarks/memory.py [--quick] [--json out.json]

Each case runs in a fresh Python process (`--case NAME`), which reports its own peak resident
set size (VmHWM) and wall time; the process's floor (Python, JAX, cobot-ik imported and
one small call compiled) is measured the same way. Cases (float64, iiwa 14 / paper arm):
- `ik` on 10^6 poses in one call (poses made in the process by FK of random configurations);
- `track` of 10^4 perturbed rectilinear paths × 3,001 steps in one call (all its outputs);
- `ik` through `solve_in_chunks` on 10^6 and 10^7 poses read from a `.npy` file by
  `NpyReader`, chunks of 65,536, each chunk's joints written to a `.npy` file by `out` (with
  the worst FK error of the chunk and its count of solved poses): memory is flat in N;
- `track` through `solve_in_chunks` on 10^3 and 10^4 paths, chunks of 500, `out` keeping each
  path's worst wrist error only.
`--quick` divides every size by 100.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

from common import random_q

HERE = os.path.dirname(os.path.abspath(__file__))
CHUNK = 65_536


def _setup():
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import cobot_ik as ck

    return jax, np, ck


def case_floor(n: int, workdir: str) -> dict:
    jax, _, ck = _setup()
    T = ck.fk(ck.IIWA14, random_q(ck.IIWA14, 10, 0))
    jax.block_until_ready(ck.ik(ck.IIWA14, T, 0.0))
    return {"what": "the floor: Python, JAX and cobot-ik imported, ik on 10 poses"}


def case_ik(n: int, workdir: str) -> dict:
    jax, np, ck = _setup()
    robot = ck.IIWA14
    q = random_q(robot, n, 0)
    T = ck.fk(robot, q)
    sol = jax.block_until_ready(ck.ik(robot, T, ck.swivel_of(robot, q)))
    return {"what": f"ik, {n:,} poses in one call", "solved": int(np.sum(sol.ok))}


def case_track(n: int, workdir: str) -> dict:
    jax, np, ck = _setup()
    sys.path.insert(0, HERE)
    from tracking import perturbed

    robot = ck.PAPER_ARM
    paths = perturbed(n, np.float64)
    q0 = ck.ik(robot, paths.pose(0.0), 0.0).q
    result = jax.block_until_ready(ck.track(robot, paths, q0, steps=3001))
    return {
        "what": f"track, {n:,} paths x 3,001 steps in one call",
        "worst_wrist_error_m": float(np.max(result.wrist_error)),
    }


def _poses_file(n: int, workdir: str) -> str:
    """`n` poses of the iiwa 14 in `workdir/poses_n.npy`, written in a subprocess (so that the
    measured process does not hold them)."""
    path = os.path.join(workdir, f"poses_{n}.npy")
    if not os.path.exists(path):
        subprocess.run(
            [
                sys.executable,
                __file__,
                "--case",
                "write_poses",
                "--n",
                str(n),
                "--workdir",
                workdir,
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )
    return path


def case_write_poses(n: int, workdir: str) -> dict:
    _, np, ck = _setup()
    path = os.path.join(workdir, f"poses_{n}.npy")
    out = np.lib.format.open_memmap(path + ".tmp", "w+", np.float64, (n, 4, 4))
    for start in range(0, n, CHUNK):
        stop = min(start + CHUNK, n)
        out[start:stop] = ck.fk(ck.IIWA14, random_q(ck.IIWA14, stop - start, start))
    out.flush()
    del out
    os.replace(path + ".tmp", path)
    return {}


def case_ik_chunked(n: int, workdir: str) -> dict:
    jax, np, ck = _setup()
    import jax.numpy as jnp

    from cobot_ik.batching import NpyReader

    robot = ck.IIWA14
    reader = NpyReader(_poses_file(n, workdir))
    poses_time = time.perf_counter()

    @jax.jit
    def solve_and_check(T):
        sol = ck.ik(robot, T, 0.0)  # swivel 0, branch 0 (some poses are out of the limits)
        err = jnp.abs(ck.fk(robot, sol.q) - T).max(axis=(-2, -1))
        return sol, jnp.where(sol.ok, err, 0.0)

    totals = {"solved": 0, "worst_fk_error": 0.0}
    with open(os.path.join(workdir, "q.npy"), "wb") as f:
        header = {"descr": np.dtype(np.float64).str, "fortran_order": False, "shape": (n, 7)}
        np.lib.format.write_array_header_2_0(f, header)

        def out(start, result):
            sol, err = result
            f.write(np.ascontiguousarray(sol.q).tobytes())
            totals["solved"] += int(np.sum(sol.ok))
            totals["worst_fk_error"] = max(totals["worst_fk_error"], float(np.max(err)))

        ck.solve_in_chunks(solve_and_check, reader, chunk=CHUNK, out=out)
    written = np.load(os.path.join(workdir, "q.npy"), mmap_mode="r").shape
    assert written == (n, 7), written
    return {
        "what": f"ik through solve_in_chunks, {n:,} poses from a file, chunks of {CHUNK:,}",
        "solve_s": time.perf_counter() - poses_time,
        **totals,
    }


def case_track_chunked(n: int, workdir: str) -> dict:
    jax, np, ck = _setup()
    sys.path.insert(0, HERE)
    from tracking import perturbed

    robot = ck.PAPER_ARM
    paths = perturbed(n, np.float64)
    q0 = np.asarray(ck.ik(robot, paths.pose(0.0), 0.0).q)
    worst = np.empty(n)

    @jax.jit
    def run(path, q0):
        return ck.track(robot, path, q0, steps=3001).wrist_error.max(axis=-1)

    def out(start, err):
        worst[start : start + len(err)] = err

    ck.solve_in_chunks(run, paths, q0, chunk=500, out=out)
    return {
        "what": f"track through solve_in_chunks, {n:,} paths x 3,001 steps, chunks of 500",
        "worst_wrist_error_m": float(worst.max()),
    }


CASES = {
    "floor": case_floor,
    "ik": case_ik,
    "track": case_track,
    "ik_chunked": case_ik_chunked,
    "track_chunked": case_track_chunked,
    "write_poses": case_write_poses,
}


def _peak_rss_kib() -> int:
    """This process's peak resident set size, KiB: VmHWM, which starts afresh at exec (unlike
    `ru_maxrss`, which a process started from a big one inherits), else `ru_maxrss`."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
    except (OSError, StopIteration, ValueError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux


def run_case(name: str, n: int, workdir: str) -> dict:
    """Run case `name` with size `n` in a fresh process; its report with `peak_rss_mib`."""
    done = subprocess.run(
        [sys.executable, __file__, "--case", name, "--n", str(n), "--workdir", workdir],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def measure(quick: bool = False) -> list[dict]:
    """Every case of the module doc, in fresh processes; a list of their reports."""
    scale = 100 if quick else 1
    plan = [
        ("floor", 10),
        ("ik", 10**6 // scale),
        ("track", 10**4 // scale),
        ("ik_chunked", 10**6 // scale),
        ("ik_chunked", 10**7 // scale),
        ("track_chunked", 10**3 // scale),
        ("track_chunked", 10**4 // scale),
    ]
    with tempfile.TemporaryDirectory() as workdir:
        return [run_case(name, n, workdir) for name, n in plan]


def table(rows: list[dict]) -> str:
    lines = ["| case | N | peak RSS MiB | wall s |", "|---|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['what']} | {r['n']:,} | {r['peak_rss_mib']:,.0f} | {r['wall_s']:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES))
    parser.add_argument("--n", type=int, default=0)
    parser.add_argument("--workdir", default=None)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", default=None, help="also write the reports to this file")
    args = parser.parse_args()
    if args.case:  # one case, in this process: print its report as the last line
        start = time.perf_counter()
        report = CASES[args.case](args.n, args.workdir)
        peak_kib = _peak_rss_kib()
        report |= {
            "case": args.case,
            "n": args.n,
            "peak_rss_mib": peak_kib / 1024,
            "wall_s": time.perf_counter() - start,
        }
        print(json.dumps(report))
        return
    rows = measure(args.quick)
    print("# peak resident memory, one process per case (VmHWM)")
    print(table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
