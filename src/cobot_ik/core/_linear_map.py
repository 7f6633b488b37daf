"""A linear map whose two directions are kept programs (`_programs`), as one JAX primitive.

The implicit derivatives of `swivel.solve` and `swivel.optimize_swivel` (`_implicit`) are
linear in the inputs' tangents. Written as plain JAX, `jax.grad` derives the transpose from the
tangent program in every process: it splits that program into a part that runs forward and one
that runs backward, with about 500 arrays passed between them for a one-pose `solve`, and
compiles both (13 s in every process, then 30 ms a call, iiwa 14, one pose, `limit_cost`).

Here the map is the primitive `cobot_ik_linear_map`, bound with a pair of programs
`(forward, backward)`: `forward(*statics, residuals, linear) -> outputs` linear in `linear`,
and `backward(*statics, residuals, cotangents) -> linear` its transpose. Evaluating it runs
`forward`'s kept program; its transpose is the same primitive with the pair swapped, so that a
gradient runs the kept backward program, with only the residuals (the primal values) as input.

Its other rules are those of the functions themselves: `jit` lowers the function inline, `vmap`
batches it, and a derivative of the map (a second-order derivative) differentiates it.
"""

from __future__ import annotations

import jax
from jax.extend.core import Primitive
from jax.interpreters import ad, batching, mlir

from ._programs import Program

__all__ = ["apply", "linear_map_p"]

linear_map_p = Primitive("cobot_ik_linear_map")
linear_map_p.multiple_results = True


def apply(pair: tuple[Program, Program], statics: tuple, residuals, linear, out_avals) -> list:
    """`pair[0](*statics, residuals, linear)` (flat lists of arrays in and out), differentiable
    with `pair[1]` as its transpose in `linear`. `statics` are hashable static arguments;
    `out_avals` the outputs' shapes and dtypes (`jax.ShapeDtypeStruct`s: given, so that a new
    process need not trace the map to learn them; the transpose's are those of `linear`)."""
    avals = tuple(jax.core.ShapedArray(a.shape, a.dtype) for a in out_avals)
    return linear_map_p.bind(
        *residuals,
        *linear,
        pair=tuple(pair),
        statics=tuple(statics),
        n_res=len(residuals),
        out_avals=avals,
    )


def _call(args, pair, statics, n_res, traced: bool) -> list:
    """The map on `args`: by the kept program (`traced` False: concrete arguments) or by the
    jitted function (inside a trace)."""
    fn = pair[0].jitted if traced else pair[0].concrete
    return list(fn(*statics, list(args[:n_res]), list(args[n_res:])))


def _impl(*args, pair, statics, n_res, out_avals):
    return _call(args, pair, statics, n_res, traced=False)


def _abstract_eval(*avals, pair, statics, n_res, out_avals):
    return list(out_avals)


def _transpose(cts, *args, pair, statics, n_res, out_avals):
    residuals, linear = args[:n_res], args[n_res:]
    if any(ad.is_undefined_primal(x) for x in residuals):  # pragma: no cover (not linear there)
        raise NotImplementedError("a linear map is linear in its linear arguments only.")
    cts = [ad.instantiate_zeros(ct) for ct in cts]
    back = tuple(x.aval for x in linear)
    return [None] * n_res + linear_map_p.bind(
        *residuals, *cts, pair=pair[::-1], statics=statics, n_res=n_res, out_avals=back
    )


def _jvp(primals, tangents, pair, statics, n_res, out_avals):
    tangents = [ad.instantiate_zeros(t) for t in tangents]
    return jax.jvp(lambda *args: _call(args, pair, statics, n_res, True), primals, tangents)


def _batch(args, dims, pair, statics, n_res, out_avals):
    # (`dims`: an int or None, not mapped, per argument, as `jax.vmap`'s `in_axes`)
    out = jax.vmap(lambda *a: _call(a, pair, statics, n_res, True), in_axes=list(dims))(*args)
    return out, [0] * len(out)


linear_map_p.def_impl(_impl)
linear_map_p.def_abstract_eval(_abstract_eval)
ad.primitive_jvps[linear_map_p] = _jvp
ad.primitive_transposes[linear_map_p] = _transpose
batching.primitive_batchers[linear_map_p] = _batch
mlir.register_lowering(
    linear_map_p,
    mlir.lower_fun(
        lambda *args, pair, statics, n_res, out_avals: _call(args, pair, statics, n_res, True),
        multiple_results=True,
    ),
)
