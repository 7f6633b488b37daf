"""An estimate of the machine's limit for a stage: a fused elementwise kernel with its operations.

A stage of cobot-ik (one analytic IK, one tracker step) is a long elementwise computation on
the batch. Its floor on a given machine is set by what it cannot avoid: its transcendental
operations (atan2, sin/cos, square roots, divisions) and reading its inputs and writing its
outputs. `op_counts` counts those operations in the stage's own jaxpr; `limit_kernel` builds
one elementwise function with exactly that many of each, chained so that XLA can neither drop
nor share them, reading and writing arrays of the stage's shapes; its throughput, measured in
the same run as the stage, is the "limit" the benchmark table compares against.

The kernel uses the same implementations as the library (`_math.atan2` and `_math.sincos`, the
vectorisable polynomial forms, and XLA's `sqrt`, `rsqrt` and division), so the ratio measures
the work around them: the algebra, the selects of the degenerate cases, the Jacobian and the
3x3 solves of the tracker. A ratio near 1 leaves nothing to gain without fewer transcendentals.

    python benchmarks/limit.py            # the counts of ik and of a tracker step
"""

from __future__ import annotations

import collections
import contextlib
from collections.abc import Callable

import jax
import jax.numpy as jnp

import cobot_ik as ck
from cobot_ik.core import _math, _vec

# Operations that the kernel reproduces; every other primitive is counted as "other".
TRANSCENDENTAL = ("atan2", "sincos", "sqrt", "rsqrt", "div")
# While counting, `_math.atan2` and `_math.sincos` are traced as XLA's own `atan2` and `sin`/`cos`
# primitives (which the library does not use), so that the jaxpr's `atan2` and `sin` are their
# calls and its `div` and `sqrt` are those outside them.
_COUNTED = {"atan2": "atan2", "sin": "sincos", "sqrt": "sqrt", "rsqrt": "rsqrt", "div": "div"}
_FREE = ("cos",)  # the other half of a sin-cos pair
# Calls whose body is inlined for counting, by the parameter that holds it.
_CALLS = {"pjit": "jaxpr", "jit": "jaxpr", "closed_call": "call_jaxpr",
          "custom_jvp_call": "call_jaxpr", "custom_vmap_call": "call"}  # fmt: skip


@contextlib.contextmanager
def _primitive_stand_ins():
    atan2, sincos = _math.atan2, _math.sincos
    _math.atan2 = jax.lax.atan2
    _math.sincos = lambda x: (jax.lax.sin(x), jax.lax.cos(x))
    try:
        yield
    finally:
        _math.atan2, _math.sincos = atan2, sincos


def _value(env: dict, atom):
    """The value number of a jaxpr variable, or of a literal (by its value)."""
    if hasattr(atom, "val"):  # a Literal
        return ("lit", repr(atom.val), str(getattr(atom, "aval", "")))
    return env[atom]


class _Counter:
    """Counts the operations of a jaxpr with calls inlined, each distinct operation once: an
    operation's value number is its primitive, parameters and the value numbers of its
    inputs, so that the same expression computed twice (which XLA's common-subexpression pass
    merges) counts once. Scan bodies are counted apart, per step."""

    def __init__(self):
        self.counts = collections.Counter()
        self.seen = {}
        self.scans = []

    def run(self, closed, inputs: list) -> list:
        jaxpr = closed.jaxpr if hasattr(closed, "jaxpr") and hasattr(closed, "consts") else closed
        consts = getattr(closed, "consts", [])
        env = {v: ("const", id(c)) for v, c in zip(jaxpr.constvars, consts, strict=False)}
        env.update(zip(jaxpr.invars, inputs, strict=True))
        for eqn in jaxpr.eqns:
            ins = [_value(env, a) for a in eqn.invars]
            name = eqn.primitive.name
            if name in _CALLS:
                outs = self.run(eqn.params[_CALLS[name]], ins)
            elif name == "scan":
                body = _Counter()
                body.run(eqn.params["jaxpr"], [("scan-in", id(eqn), i) for i in range(len(ins))])
                self.scans.append((eqn.params["length"], body.counts))
                outs = [("scan-out", id(eqn), i) for i in range(len(eqn.outvars))]
            else:
                key = (name, str(eqn.params), tuple(ins))
                if key not in self.seen:
                    self.seen[key] = len(self.seen)  # value numbers: small ints, cheap to hash
                    if name in _COUNTED:
                        self.counts[_COUNTED[name]] += 1
                    elif name not in _FREE:
                        self.counts["other"] += 1
                    for param in eqn.params.values():  # cond branches, loops: counted inside
                        for sub in param if isinstance(param, list | tuple) else (param,):
                            if hasattr(getattr(sub, "jaxpr", sub), "eqns"):
                                inner = getattr(sub, "jaxpr", sub)
                                self.run(
                                    sub, [("opaque", id(eqn), i) for i in range(len(inner.invars))]
                                )
                outs = [(self.seen[key], i) for i in range(len(eqn.outvars))]
            env.update(zip(eqn.outvars, outs, strict=True))
        return [_value(env, a) for a in jaxpr.outvars]


def op_counts(fn: Callable, *args, scan_body: bool = False) -> dict[str, int]:
    """The operations of `fn(*args)` for one batch element (pass unbatched `args`).

    Returns a dict with the counts of `TRANSCENDENTAL` (`sincos` counts a sin-cos pair) and
    "other" (every other primitive: arithmetic, selects, comparisons, slices). With
    `scan_body=True`, those of the body of the longest `lax.scan` in `fn` (one time step)
    instead of the whole function.
    """
    with _primitive_stand_ins():
        closed = jax.make_jaxpr(fn)(*args)
    counter = _Counter()
    counter.run(closed, [("in", i) for i in range(len(closed.jaxpr.invars))])
    counts = counter.counts
    if scan_body:
        if not counter.scans:
            raise ValueError("fn has no lax.scan")
        counts = max(counter.scans, key=lambda s: s[0])[1]
    return {k: int(counts.get(k, 0)) for k in (*TRANSCENDENTAL, "other")}


def limit_kernel(
    counts: dict[str, int], n_inputs: int, n_outputs: int, chains: int = 8
) -> Callable:
    """An elementwise function of a `(N, ...)` array (`n_inputs` numbers per element, e.g.
    `(N, 4, 4)` poses with 16) to a `(N, n_outputs)` array that
    performs `counts[op]` of each operation of `TRANSCENDENTAL` per element, dealt round-robin onto
    `chains` independent chains (each operation's argument depends on the previous result of
    its chain and on an input, so that none can be removed or shared, while the chains give
    the processor the independent work that a real computation has); the chains are summed, and
    the sum is written once and added to the inputs (taken cyclically) for the outputs."""
    # Grouped by kind; dealing them round-robin onto the chains mixes the kinds in each.
    ops = [op for op in TRANSCENDENTAL for _ in range(counts.get(op, 0))]

    def kernel(x: jax.Array) -> jax.Array:
        x = x.reshape(x.shape[0], -1)
        cols = [x[:, i] for i in range(n_inputs)]
        chain = [cols[j % n_inputs] for j in range(chains)]
        for i, op in enumerate(ops):
            a, b = chain[i % chains], cols[(i + 1) % n_inputs]
            if op == "atan2":
                a = _math.atan2(a, b + 1.5)
            elif op == "sincos":
                s, c = _math.sincos(a)
                a = s * b + c
            elif op == "sqrt":
                a = jnp.sqrt(a * a + b * b + 0.5)
            elif op == "rsqrt":
                a = jax.lax.rsqrt(a * a + b * b + 0.5)
            else:
                a = a / (b * b + 1.5)
            chain[i % chains] = a
        a = sum(chain[1:], chain[0])
        # Written once: XLA's CPU loops would otherwise recompute the chain for every output.
        a = _vec.materialize(a)
        return a[:, None] + x[:, [i % n_inputs for i in range(n_outputs)]]

    return kernel


def ik_counts(robot: ck.Robot = ck.IIWA14) -> dict[str, int]:
    """`op_counts` of `ck.ik` on one pose (a given swivel angle and branch)."""
    T = ck.fk(robot, jnp.full(7, 0.3))
    return op_counts(lambda T: ck.ik(robot, T, 0.3, 0), T)


def track_step_counts(robot: ck.Robot = ck.PAPER_ARM) -> dict[str, int]:
    """`op_counts` of one time step of `ck.track` (Euler, decoupled, no null space) on the
    paper's rectilinear path."""
    from cobot_ik import paper

    path = paper.rectilinear().path
    return op_counts(lambda p: ck.track(robot, p, steps=11), path, scan_body=True)


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    print("ik:", ik_counts())
    print("track step:", track_step_counts())
