"""Latency of one question at a time: one pose a call, first calls in fresh processes and steady.

    python benchmarks/latency.py [--quick] [--pairs 2] [--rows fk ik ...] [--skip-kernels]
                                 [--json benchmarks/latency.json]

The calls (iiwa 14 `ck.IIWA14` unless noted; NumPy input; float64 unless noted):
- `fk(robot, q)`, q `(7,)`; `ik(robot, T, 0.3)`, T `(4, 4)`;
- `solve(robot, T)` in float32 (x64 off in that process, T float32) and in float64;
- `solve(robot, T, objectives.Nearest(q_seed))`, q_seed the pose's configuration plus
  N(0, 0.3 rad) per joint; `solve(robot, T, None)`;
- `track(PAPER_ARM, path)` of the paper's rectilinear path (`paper.rectilinear()`, dt 1 ms:
  3,001 steps);
- `jax.grad(lambda T: solve(robot, T).q.sum())(T)`, T a JAX float64 array.

Three figures a call, each measured in a fresh Python process (`--child NAME`), which times
`import jax` + `import cobot_ik` apart and then, from just after the import to the main
output read back with `np.asarray`:
- first call, new machine: `COBOT_IK_CACHE` names a new, empty folder (the library's program
  cache; `COBOT_IK_CACHE=0` would turn it off; where the library has no such cache the variable
  does nothing) and JAX's own persistent cache is off (`JAX_COMPILATION_CACHE_DIR` unset and
  not configured);
- first call, second process: another fresh process on the same, now filled, folder;
- steady: in each process after its first call, the median of N one-pose calls (different
  poses; 1,000, 20 for `track` and the gradient; `--quick` 20 and 5), each read back. (This
  shared machine has stretches of some 30-60 ms in which a one-pose `fk` takes 150-220 µs
  instead of 40-60, at any time in a process: 200 calls could fall inside one.)
- steady, async dispatch off: a third process on the filled folder with JAX's
  `jax_cpu_enable_async_dispatch` off (a user's choice, made before JAX's first computation:
  the CPU runs a program in the calling thread instead of handing it to a worker thread; the
  library does not change JAX's configuration), its steady calls as above.
A child's warnings (a cache entry unreadable, a folder unwritable) go into its row and onto the
progress line. The pair of processes runs `--pairs` times (2; 1 in `--quick`), each pair on a
new folder, one call after the other, so that the machine's load falls on all calls alike; the
table gives the first calls of every pair and the median of the processes' steady medians. Each
row has its goal beside it (new machine s / second process s / steady).

Kernels: for each public program, one pose, float64, the compiled XLA program of
`jax.jit(lambda ...: public_call(...)).lower(...).compile(options).as_text()`, with the XLA
options the library compiles its own one-pose programs with (`_programs.SMALL_OPTIONS`, through
`_programs.compile_with`), so
that the program is the one a user's call runs; counted by this rule:
walk the computations the program runs, from ENTRY through the bodies and conditions of
`while` loops, the branches of `conditional` and the computations of `call` (not the bodies of
fusions, nor the scalar computations applied by reduce, sort, scatter, ...); there, every
instruction whose opcode is `fusion` is a fused kernel; every other instruction is a kernel of
its own (`copy`, `gather`, `dynamic-slice`, an unfused `reduce`, `custom-call`, ...) except the
free ones (`parameter`, `constant`, `get-tuple-element`, `tuple`, `bitcast`, `after-all`) and
the control flow itself (`while`, `conditional`, `call`), which is counted apart. A kernel in a
loop body counts once, however many times the loop runs. A loop that XLA runs as one kernel (a
`call` marked `xla_cpu_small_call`: `_programs.SMALL_OPTIONS`) is counted apart as well, its
kernels still counted as above.

Each compiled program is then called directly (its arguments on the device, the result waited
for; median of 300 calls): the floor under the public call.

Peers: the one-pose figures of `peers.json` (`peers.py`, its own run and venv) beside the table.

Prints markdown tables and writes `--json` (default `benchmarks/latency.json`; none in
`--quick` unless given). `run.py` calls `measure` and puts its report into `results.json`
("latency") and `results.md`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
POSES = 256
SEED_NOISE = 0.3  # rad: the seeds of Nearest are the poses' configurations plus this noise
CHILD_TIMEOUT = 900  # s, one fresh process
STEADY_CALLS = 1000  # one-pose calls a process, after its first
CACHE_VARIABLES = ("JAX_COMPILATION_CACHE_DIR", "JAX_ENABLE_COMPILATION_CACHE", "JAX_ENABLE_X64")
"""Removed from the fresh processes' environment: JAX's persistent cache stays off, and each
process sets x64 itself."""


@dataclasses.dataclass(frozen=True)
class Call:
    """One row: a one-pose public call and its goals (s, s, s)."""

    name: str
    label: str
    goal_new: float
    goal_second: float
    goal_steady: float
    x64: bool = True
    slow: bool = False  # fewer steady calls, shown in ms


CALLS = (
    Call("fk", "fk(robot, q)", 2, 0.3, 15e-6),
    Call("ik", "ik(robot, T, 0.3)", 2, 0.3, 20e-6),
    Call("solve_f32", "solve(robot, T), float32", 4, 0.5, 100e-6, x64=False),
    Call("solve", "solve(robot, T)", 4, 0.5, 100e-6),
    Call("solve_nearest", "solve(robot, T, Nearest(q_seed))", 4, 0.5, 120e-6),
    Call("solve_none", "solve(robot, T, None)", 3, 0.5, 60e-6),
    Call("track", "track(PAPER_ARM, paper path), 3,001 steps", 3, 0.5, 10e-3, slow=True),
    Call("grad_solve", "jax.grad(solve(robot, T).q.sum())", 6, 1, 1e-3, slow=True),
)
BY_NAME = {c.name: c for c in CALLS}


# --- in the fresh process -----------------------------------------------------------------------


def _one_pose_call(name: str, jax, np, ck, data):
    """`f(i) -> array`: call `name` on pose `i` (NumPy input); the array is its main output."""
    robot = ck.IIWA14
    q, T, seeds = data["q"], data["T"], data["seeds"]
    if name == "fk":
        return lambda i: ck.fk(robot, q[i])
    if name == "ik":
        return lambda i: ck.ik(robot, T[i], 0.3).q
    if name == "solve_f32":
        T32 = T.astype(np.float32)
        return lambda i: ck.solve(robot, T32[i]).q
    if name == "solve":
        return lambda i: ck.solve(robot, T[i]).q
    if name == "solve_nearest":
        return lambda i: ck.solve(robot, T[i], ck.objectives.Nearest(seeds[i])).q
    if name == "solve_none":
        return lambda i: ck.solve(robot, T[i], None).q
    if name == "track":
        path = ck.paper.rectilinear().path
        return lambda i: ck.track(ck.PAPER_ARM, path).q
    if name == "grad_solve":
        grad = jax.grad(lambda T: ck.solve(robot, T).q.sum())
        return lambda i: grad(jax.numpy.asarray(T[i]))
    raise ValueError(f"unknown call {name!r}")


def child(name: str, poses: str, repeats: int, inline: bool = False) -> dict:
    """Run in a fresh process: the import, the first call and `repeats` steady calls of `name`;
    `inline`: with JAX's `jax_cpu_enable_async_dispatch` off (programs run in the calling
    thread)."""
    start = time.perf_counter()
    import jax

    jax.config.update("jax_enable_x64", BY_NAME[name].x64)
    if inline:
        jax.config.update("jax_cpu_enable_async_dispatch", False)
    import numpy as np

    import cobot_ik as ck

    imported = time.perf_counter()
    data = dict(np.load(poses))
    begin = time.perf_counter()
    call = _one_pose_call(name, jax, np, ck, data)
    out = np.asarray(call(0))
    first = time.perf_counter() - begin
    times = []
    for k in range(repeats):
        i = 1 + k % (len(data["T"]) - 1)
        t = time.perf_counter()
        np.asarray(call(i))
        times.append(time.perf_counter() - t)
    return {
        "call": name,
        "import_s": imported - start,
        "first_s": first,
        "steady_s": float(np.median(times)),
        "steady_calls": repeats,
        "shape": list(out.shape),
        "dtype": str(out.dtype),
        "jax_cache_dir": jax.config.jax_compilation_cache_dir,
    }


# --- the fresh processes ------------------------------------------------------------------------


def _poses(path: str) -> None:
    """`POSES` configurations of the iiwa 14 (`random_q`, seed 1), their poses and seeds."""
    _, np, ck = _setup()
    from common import random_q

    q = random_q(ck.IIWA14, POSES, seed=1)
    seeds = q + np.random.default_rng(2).normal(0.0, SEED_NOISE, q.shape)
    np.savez(path, q=q, T=np.asarray(ck.fk(ck.IIWA14, q), np.float64), seeds=seeds)


def _setup():
    import jax

    jax.config.update("jax_enable_x64", True)
    import numpy as np

    import cobot_ik as ck

    return jax, np, ck


def run_child(name: str, poses: str, cache: str, repeats: int, inline: bool = False) -> dict:
    """`child(name, inline=inline)` in a fresh process with `COBOT_IK_CACHE=cache`; its report,
    with the process's wall time, or with `error` where it failed."""
    env = {k: v for k, v in os.environ.items() if k not in CACHE_VARIABLES}
    env["COBOT_IK_CACHE"] = cache
    command = [sys.executable, os.path.abspath(__file__), "--child", name]
    command += ["--poses", poses, "--repeats", str(repeats)] + (["--inline"] if inline else [])
    start = time.perf_counter()
    try:
        done = subprocess.run(
            command, env=env, capture_output=True, text=True, timeout=CHILD_TIMEOUT
        )
    except subprocess.TimeoutExpired:
        return {"call": name, "error": f"timed out after {CHILD_TIMEOUT} s"}
    wall = time.perf_counter() - start
    if done.returncode != 0:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        print(done.stderr[-3000:], file=sys.stderr, flush=True)
        return {"call": name, "error": f"exit {done.returncode}: {tail[0]}", "process_s": wall}
    warnings = [line for line in done.stderr.splitlines() if "Warning" in line]
    report = json.loads(done.stdout.strip().splitlines()[-1]) | {"process_s": wall}
    return report | {"warnings": warnings} if warnings else report


def _files(folder: str) -> int:
    return sum(len(files) for _, _, files in os.walk(folder))


def _median(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def measure_calls(quick: bool, pairs: int, names=None) -> list[dict]:
    """The rows of `CALLS` (or of `names`): per pair of fresh processes the first calls and the
    cache's files, and the median steady time."""
    calls = [BY_NAME[n] for n in names] if names else list(CALLS)
    runs = {c.name: [] for c in calls}
    with tempfile.TemporaryDirectory(prefix="cobot_ik_latency_") as work:
        poses = os.path.join(work, "poses.npz")
        _poses(poses)
        for pair in range(pairs):
            for c in calls:
                cache = os.path.join(work, f"cache_{c.name}_{pair}")
                os.makedirs(cache)
                repeats = (5 if quick else 20) if c.slow else (20 if quick else STEADY_CALLS)
                new = run_child(c.name, poses, cache, repeats)
                files = _files(cache)
                second = run_child(c.name, poses, cache, repeats)
                inline = run_child(c.name, poses, cache, repeats, inline=True)
                runs[c.name].append(
                    {"new": new, "second": second, "inline": inline, "cache_files": files}
                )
                shutil.rmtree(cache, ignore_errors=True)
                print(f"  {c.name}, pair {pair + 1}: {_brief(new)}; {_brief(second)}", flush=True)
    rows = []
    for c in calls:
        children = [r[k] for r in runs[c.name] for k in ("new", "second")]
        errors = [ch["error"] for ch in children if "error" in ch]
        steady = _median([ch.get("steady_s") for ch in children])
        inline = _median([r["inline"].get("steady_s") for r in runs[c.name]])
        rows.append(
            {
                "call": c.name,
                "operation": c.label,
                "dtype": "float64" if c.x64 else "float32",
                "new_s": [r["new"].get("first_s") for r in runs[c.name]],
                "second_s": [r["second"].get("first_s") for r in runs[c.name]],
                "steady_us": None if steady is None else steady * 1e6,
                "steady_inline_us": None if inline is None else inline * 1e6,
                "steady_calls": children[0].get("steady_calls"),
                "import_s": [ch.get("import_s") for ch in children],
                "process_s": [ch.get("process_s") for ch in children],
                "cache_files": [r["cache_files"] for r in runs[c.name]],
                "jax_cache_dir": sorted({str(ch.get("jax_cache_dir")) for ch in children}),
                "output": children[0].get("shape"),
                "goal": {
                    "new_s": c.goal_new,
                    "second_s": c.goal_second,
                    "steady_us": c.goal_steady * 1e6,
                },
                "error": "; ".join(errors) or None,
                "warnings": [w for ch in children for w in ch.get("warnings", [])],
            }
        )
    return rows


def _brief(report: dict) -> str:
    if "error" in report:
        return f"FAILED ({report['error']})"
    brief = f"import {report['import_s']:.1f} s, first {report['first_s']:.2f} s"
    return brief + "".join(f"\n    {w}" for w in report.get("warnings", []))


# --- kernels ------------------------------------------------------------------------------------

_HEADER = re.compile(r"^(ENTRY\s+)?%?([^\s(]+)\s.*\{\s*$")
_INSTRUCTION = re.compile(r"^\s*(?:ROOT\s+)?%?[^\s=]+\s*=\s*.*?\s([a-z][a-z0-9\-]*)\((.*)$")
_CONTROL = {"while": "while", "conditional": "conditional", "call": "call"}
_FREE = {"parameter", "constant", "get-tuple-element", "tuple", "bitcast", "after-all"}
_CALLEES = re.compile(
    r"(?:condition|body|to_apply|true_computation|false_computation)=%?([\w.\-]+)"
    r"|branch_computations=\{([^}]*)\}"
)


def count_kernels(hlo: str) -> dict:
    """Kernels of a compiled program's HLO text by the module doc's rule: `fusion`, `other`
    (with `other_ops`, by opcode), `while`, `conditional`."""
    computations, entry, current = {}, None, None
    for line in hlo.splitlines():
        if not line.startswith((" ", "\t")):
            header = _HEADER.match(line)
            if header and not line.startswith("HloModule"):
                current = computations.setdefault(header.group(2), [])
                entry = header.group(2) if header.group(1) else entry
            elif line.startswith("}"):
                current = None
            continue
        match = _INSTRUCTION.match(line) if current is not None else None
        if match:
            current.append((match.group(1), match.group(2)))
    if entry is None:
        raise ValueError("no ENTRY computation in the HLO text")
    counts = {"fusion": 0, "other": 0, "while": 0, "conditional": 0, "call": 0, "one_kernel": 0}
    other: dict[str, int] = {}
    seen, todo = set(), [entry]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        for opcode, rest in computations.get(name, []):
            if opcode in _CONTROL:
                counts[opcode] += 1
                counts["one_kernel"] += opcode == "call" and "xla_cpu_small_call" in rest
                for single, several in _CALLEES.findall(rest):
                    todo += (
                        [single] if single else [s.strip().lstrip("%") for s in several.split(",")]
                    )
            elif opcode == "fusion":
                counts["fusion"] += 1
            elif opcode not in _FREE:
                counts["other"] += 1
                other[opcode] = other.get(opcode, 0) + 1
    return counts | {"other_ops": dict(sorted(other.items(), key=lambda kv: -kv[1]))}


def programs(jax, np, ck) -> dict:
    """The public programs whose kernels are counted: name -> (function, its arguments)."""
    from common import random_q

    robot = ck.IIWA14
    q = random_q(robot, 1, seed=1)[0]
    T = np.asarray(ck.fk(robot, q))
    seed = q + 0.1
    line = ck.paper.rectilinear().path  # a LinePath, traced: its first 11 steps
    return {
        "ik(robot, T, 0.3)": (lambda T: ck.ik(robot, T, 0.3), (T,)),
        "ik_all(robot, T, 0.3)": (lambda T: ck.ik_all(robot, T, 0.3), (T,)),
        "fk(robot, q)": (lambda q: ck.fk(robot, q), (q,)),
        "solve(robot, T)": (lambda T: ck.solve(robot, T), (T,)),
        "solve(robot, T, Nearest(q_seed))": (
            lambda T, s: ck.solve(robot, T, ck.objectives.Nearest(s)),
            (T, seed),
        ),
        "solve(robot, T, None)": (lambda T: ck.solve(robot, T, None), (T,)),
        "feasible_swivel(robot, T)": (lambda T: ck.feasible_swivel(robot, T), (T,)),
        "optimize_swivel(robot, T)": (lambda T: ck.optimize_swivel(robot, T), (T,)),
        "track(PAPER_ARM, paper path), 11 steps": (
            lambda path: ck.track(ck.PAPER_ARM, path, steps=11),
            (line,),
        ),
        "grad of solve(robot, T).q.sum()": (
            jax.grad(lambda T: ck.solve(robot, T).q.sum()),
            (T,),
        ),
        "grad of optimize_swivel(robot, T).q.sum()": (
            jax.grad(lambda T: ck.optimize_swivel(robot, T).q.sum()),
            (T,),
        ),
    }


def measure_kernels(calls: int = 300) -> list[dict]:
    """`count_kernels` of each of `programs`, with its compile time and the median time of
    `calls` direct calls of the compiled program (its arguments already on the device, the
    result waited for: the floor under the public call, which adds its checks, its choice of
    program and the reading of NumPy input); first a program of one kernel, JAX's own floor."""
    jax, np, ck = _setup()
    from cobot_ik.core import _programs

    floor = {"one kernel: jax.jit(lambda q: q + 1)(q)": (lambda q: q + 1, (np.zeros(7),))}
    rows = []
    for name, (fn, args) in (floor | programs(jax, np, ck)).items():
        start = time.perf_counter()
        compiled = _programs.compile_with(jax.jit(fn).lower(*args), _programs.SMALL_OPTIONS)
        rows.append({"program": name, **count_kernels(compiled.as_text())})
        rows[-1]["compile_s"] = time.perf_counter() - start
        rows[-1]["direct_us"] = _direct_us(jax, compiled, args, calls)
        print(
            f"  {name}: {rows[-1]['fusion']} fusions, {rows[-1]['other']} other,"
            f" {rows[-1]['direct_us']:.1f} µs a direct call",
            flush=True,
        )
    return rows


def _direct_us(jax, compiled, args, calls: int) -> float:
    """Median µs of `compiled(*args)` with `args` on the device, waited for (after 20 calls)."""
    args = jax.device_put(args)
    times = []
    for _ in range(calls + 20):
        t = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t)
    return statistics.median(times[20:]) * 1e6


# --- peers, report ------------------------------------------------------------------------------


def peers(path: str = os.path.join(HERE, "peers.json")) -> dict | None:
    """The one-pose figures of `peers.json` (median µs of single-pose calls), general poses."""
    if not os.path.exists(path):
        return None
    with open(path) as f:
        report = json.load(f)
    rows = [
        {"library": r["library"], "us_per_pose": r["us_per_pose"]}
        for r in report.get("rows", [])
        if r.get("poses") == "general" and r.get("us_per_pose") is not None
    ]
    return {"machine": report.get("machine"), "rows": rows}


def measure(quick: bool = False, pairs: int | None = None, names=None, kernels=True) -> dict:
    """The report `run.py` keeps under "latency": `calls`, `kernels` and `peers`."""
    from common import machine_info

    pairs = pairs or (1 if quick else 2)
    report = {"machine": machine_info(), "quick": quick, "pairs": pairs}
    print("## latency: first calls in fresh processes, steady calls", flush=True)
    report["calls"] = measure_calls(quick, pairs, names)
    if kernels:
        print("## latency: kernels of the compiled one-pose programs", flush=True)
        report["kernels"] = measure_kernels(30 if quick else 300)
    report["peers"] = peers()
    return report


def _seconds(values: list) -> str:
    return ", ".join("failed" if v is None else f"{v:.2f}" for v in values)


def _steady(us: float | None, slow: bool, digits: int | None = None) -> str:
    """`us` µs as the table shows it: in ms where `slow`; `digits` decimals (default 2 for ms,
    0 for µs)."""
    if us is None:
        return "failed"
    if slow:
        return f"{us / 1e3:.{2 if digits is None else digits}f} ms"
    return f"{us:,.{digits or 0}f} µs"


def _met(r: dict) -> str:
    g = r["goal"]
    checks = (
        ("new", r["new_s"], g["new_s"]),
        ("second", r["second_s"], g["second_s"]),
        ("steady", [r["steady_us"]], g["steady_us"]),
    )
    met = [k for k, v, goal in checks if v and all(x is not None and x <= goal for x in v)]
    return ", ".join(met) or "none"


def calls_table(rows: list[dict]) -> str:
    lines = [
        "| call (one pose, iiwa 14, NumPy input) | dtype | first call, new machine s"
        " | first call, second process s | steady (median) | steady, async dispatch off"
        " | goal: new / second / steady | goal met | files in the cache |",
        "|---|---|---:|---:|---:|---:|---|---|---:|",
    ]
    for r in rows:
        slow = BY_NAME[r["call"]].slow
        g = r["goal"]
        goal_steady = _steady(g["steady_us"], slow, digits=0)
        goal = f"{g['new_s']:g} s / {g['second_s']:g} s / {goal_steady}"
        files = ", ".join(map(str, r["cache_files"]))
        lines.append(
            f"| {r['operation']} | {r['dtype']} | {_seconds(r['new_s'])}"
            f" | {_seconds(r['second_s'])} | {_steady(r['steady_us'], slow)}"
            f" | {_steady(r.get('steady_inline_us'), slow)} | {goal}"
            f" | {_met(r)} | {files} |"
        )
    return "\n".join(lines)


def kernels_table(rows: list[dict]) -> str:
    lines = [
        "| program (one pose, float64) | fusions | other kernels | kernels | while loops"
        " | loops run as one kernel | conditionals | called directly | other kernels, by opcode |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        ops = ", ".join(f"{k} {v}" for k, v in r["other_ops"].items())
        direct = "-" if r.get("direct_us") is None else _us(r["direct_us"])
        lines.append(
            f"| {r['program']} | {r['fusion']} | {r['other']} | {r['fusion'] + r['other']}"
            f" | {r['while']} | {r.get('one_kernel', 0)} | {r['conditional']} | {direct} | {ops} |"
        )
    return "\n".join(lines)


def _peers_line(p: dict) -> str:
    others = [r for r in p["rows"] if not r["library"].startswith("cobot-ik")]
    ours = [r for r in p["rows"] if r["library"].startswith("cobot-ik")]
    line = (
        "Peers, one pose a call (`peers.json`: median of single-pose calls, general poses, on"
        f" {p['machine']}): " + "; ".join(f"{r['library']} {_us(r['us_per_pose'])}" for r in others)
    )
    if ours:
        line += " (cobot-ik in that run: " + "; ".join(
            f"{r['library'].removeprefix('cobot-ik ')} {_us(r['us_per_pose'])}" for r in ours
        )
        line += ")"
    return line + "."


def markdown(report: dict) -> str:
    """The tables of `measure`'s report, with the import time, the cache and the peers."""
    m, calls, pairs = report["machine"], report["calls"], report["pairs"]
    imports = [s for r in calls for s in r["import_s"] if s is not None]
    steady = {BY_NAME[r["call"]].slow: r["steady_calls"] for r in calls}
    parts = [
        f"On {m['cpu']} ({m['cores']} cores), commit {m['commit']}, {m['date']}"
        f"{'; QUICK RUN: not for quoting' if report['quick'] else ''}. Each first call in a"
        f" fresh process, {pairs} pair{'s' if pairs > 1 else ''} of processes per call (the"
        " figures in order): the new machine's on an empty `COBOT_IK_CACHE` folder, the second"
        " process's on the same folder; JAX's persistent cache off; from just after the import"
        " to the result read back. Steady: the median of the processes' medians of one-pose"
        f" calls (a new pose each, result read back; {steady.get(False, '-')} calls,"
        f" {steady.get(True, '-')} for track and the gradient). Files in the cache: after the"
        " first process of each pair.",
        "",
    ]
    if imports:
        parts += [
            f"`import jax` + `import cobot_ik`: median {statistics.median(imports):.2f} s"
            f" ({min(imports):.2f}-{max(imports):.2f} s over {len(imports)} processes).",
            "",
        ]
    parts.append(calls_table(calls))
    if report.get("peers") and report["peers"]["rows"]:
        parts += ["", _peers_line(report["peers"])]
    if report.get("kernels"):
        parts += [
            "",
            "Kernels of the compiled one-pose programs (`jax.jit(...).lower(...)` compiled by"
            " `_programs.compile_with(..., SMALL_OPTIONS)`, XLA CPU, the options of the"
            " library's own one-pose programs): the `fusion` instructions and the other"
            " non-free ones of ENTRY and of the loop and conditional bodies, each counted once"
            " (a loop run as one kernel too; the rule in"
            " `latency.py`); called directly: the median time of the compiled program called"
            " with its arguments on the device, the result waited for (the floor under the"
            " public call; the first row is a program of one kernel, JAX's own floor).",
            "",
            kernels_table(report["kernels"]),
        ]
    return "\n".join(parts)


def _us(us: float) -> str:
    return f"{us:,.0f} µs" if us >= 100 else f"{us:.1f} µs"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="few steady calls, one pair")
    parser.add_argument("--pairs", type=int, default=None, help="pairs of fresh processes")
    parser.add_argument("--rows", nargs="+", choices=sorted(BY_NAME), help="only these calls")
    parser.add_argument("--skip-kernels", action="store_true")
    parser.add_argument("--json", default=None, help="default benchmarks/latency.json")
    parser.add_argument("--child", choices=sorted(BY_NAME), help=argparse.SUPPRESS)
    parser.add_argument("--inline", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--poses", help=argparse.SUPPRESS)
    parser.add_argument("--repeats", type=int, default=200, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:  # one fresh process: its report as the last line
        print(json.dumps(child(args.child, args.poses, args.repeats, args.inline)))
        return
    report = measure(args.quick, args.pairs, args.rows, not args.skip_kernels)
    from common import machine

    print(f"\n# Latency (one question at a time)\n\n{machine()}\n\n{markdown(report)}")
    path = args.json or (None if args.quick else os.path.join(HERE, "latency.json"))
    if path:
        with open(path, "w") as f:
            json.dump(report, f, indent=2)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
