"""The figure of a retimed path (`cobot_ik.plot.retimed`): the path speed under its limit
curves, and the joints' speeds and accelerations against their limits."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure

from ..core import _spline as spline
from ..paths import _reachability as reach
from ..paths.retiming import Retimed
from ._plot_time import LIMIT_STYLE


def retimed(r: Retimed, qd_max, qdd_max, *, index: tuple = (), title: str | None = None) -> Figure:
    """Three panels for one path of a `retime` result (`index` into its batch axes; default
    the first path):

    - the path speed ṡ(s) under the velocity limit curve `min_j qd_max_j / |dq_j/ds|` and the
      limit curve of both limits (the largest ṡ from which the acceleration limits can still
      be met at that sample: TOPP-RA's maximum velocity curve);
    - `|q̇_j| / qd_max_j` and `|q̈_j| / qdd_max_j` against time, the 7 joints, with the limit 1
      dashed (joints without a limit are left out).

    Args:
        r: the `Retimed`.
        qd_max, qdd_max: `(7,)` the limits it was retimed with (rad/s, rad/s²).
        index: which path of a batch (a tuple of indices into its batch axes).
        title: the figure's title.

    Returns:
        The figure.
    """
    if r.t.ndim > 1 and not index:
        index = (0,) * (r.t.ndim - 1)
    pick = lambda x: np.asarray(x)[index] if index else np.asarray(x)  # noqa: E731
    t, s, sd = pick(r.t), pick(r.s), pick(r.sd)
    q, qd, qdd, dq = pick(r.q), pick(r.qd), pick(r.qdd), pick(r.dq_ds)
    s = np.broadcast_to(s, t.shape)
    qd_max = np.broadcast_to(np.asarray(qd_max, np.float64), (7,))
    qdd_max = np.broadcast_to(np.asarray(qdd_max, np.float64), (7,))
    with np.errstate(divide="ignore"):
        speed_curve = np.min(qd_max / np.abs(dq), axis=-1)
    ddq = spline.knot_second_derivatives(
        jnp.asarray(s)[:, None, None], jnp.asarray(q)[..., None], jnp.asarray(dq)[..., None]
    )
    top = reach.limit_x(
        jnp.asarray(dq)[..., None],
        ddq,
        jnp.diff(jnp.asarray(s))[:, None],
        jnp.asarray(qd_max)[:, None],
        jnp.asarray(qdd_max)[:, None],
    )
    both_curve = np.sqrt(np.asarray(top)[:, 0])

    fig = Figure(figsize=(8.0, 8.0), layout="constrained")
    ax_s, ax_v, ax_a = fig.subplots(3, 1)
    ceiling = 1.5 * np.max(sd) if np.max(sd) > 0 else 1.0
    ax_s.plot(s, np.minimum(speed_curve, ceiling), **LIMIT_STYLE, label="velocity limits")
    ax_s.plot(
        s,
        np.minimum(both_curve, ceiling),
        color="tab:orange",
        linewidth=1.2,
        label="velocity and acceleration limits",
    )
    ax_s.plot(s, sd, color="tab:blue", linewidth=1.6, label="ṡ, retimed")
    ax_s.set_xlabel("s")
    ax_s.set_ylabel("ṡ (1/s)")
    ax_s.set_ylim(0, ceiling)
    ax_s.legend(fontsize="small")
    for ax, values, limits, name in (
        (ax_v, qd, qd_max, "|q̇| / qd_max"),
        (ax_a, qdd, qdd_max, "|q̈| / qdd_max"),
    ):
        for j in range(7):
            if np.isfinite(limits[j]) and limits[j] > 0:
                ax.plot(t, np.abs(values[:, j]) / limits[j], linewidth=1.0, label=f"q{j + 1}")
        ax.axhline(1.0, **LIMIT_STYLE)
        ax.set_ylabel(name)
        ax.set_xlabel("t (s)")
        ax.set_ylim(0, 1.3)  # (room for the legend above the limit)
        ax.grid(alpha=0.3)
    handles, _ = ax_v.get_legend_handles_labels()
    if handles:
        ax_v.legend(fontsize="small", ncol=7, loc="upper center", frameon=False)
    ax_s.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig
