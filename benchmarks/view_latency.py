"""The view's solve-and-redraw latency: 1,000 target updates in a loop, as a dragged target
frame sends them, one in ten out of reach (`View.set_target`: `solve` by the joint-limit cost
or nearest, then the arm, the elbow circle with `feasible_swivel`, the ghosts with `ik_all`,
the controls), with a headless Chromium connected where there is one. Prints the median, 95th
percentile and largest latency, and how many took over 50 ms; before them, how long the first
frame took after the imports and the first target after the first frame (a second run of this
script measures what a user meets on a second run: the programs loaded from the cache).

    python benchmarks/view_latency.py [--updates 1000] [--mode limits|nearest]
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import time

STARTED = time.perf_counter()
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import cobot_ik as ck  # noqa: E402
from cobot_ik import view  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from helpers import headless_chromium  # noqa: E402  (the test's browser)

IMPORTED = time.perf_counter()


def connect(url: str):
    """A headless Chromium on `url` (None where Debian's chromium or chromedriver is missing)."""
    driver = headless_chromium()
    if driver is not None:
        driver.get(url)
    return driver


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=1000)
    parser.add_argument("--mode", choices=view.MODES, default="limits")
    args = parser.parse_args()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    start = time.perf_counter()
    shown = view.show(ck.IIWA14, port=port)  # returns with its first frame drawn
    first_frame = time.perf_counter() - start
    driver = connect(shown.url)
    try:
        start = time.perf_counter()
        shown.set_target(shown.T)  # waits for solve's program of the mode in use
        first_drag = time.perf_counter() - start
        print(
            f"first frame {first_frame:.2f} s after import (the controls with it), the first"
            f" target solved {first_drag:.2f} s after it ({IMPORTED - STARTED:.2f} s of imports)"
        )
        shown.set_mode(args.mode)
        T0 = shown.T.copy()
        angle = np.linspace(0, 4 * np.pi, args.updates)
        targets = np.repeat(T0[None], args.updates, axis=0)
        targets[:, :3, 3] += 0.05 * np.stack([np.cos(angle), np.sin(angle), 0 * angle], -1)
        targets[::10, :3, 3] += [2.0, 0.0, 0.0]  # one in ten out of reach: the failure path
        for T in targets[:5]:  # every program compiled
            shown.set_target(T)
        seconds, ok = [], 0
        for T in targets:
            start = time.perf_counter()
            shown.set_target(T)
            seconds.append(time.perf_counter() - start)
            ok += shown.ok
        ms = np.asarray(seconds) * 1e3
        browser = "a headless Chromium connected" if driver else "no browser connected"
        print(
            f"view latency, iiwa14, mode {args.mode}, {args.updates} updates ({ok} solved),"
            f" {browser}: median {np.median(ms):.1f} ms, 95th percentile"
            f" {np.percentile(ms, 95):.1f} ms, max {ms.max():.1f} ms,"
            f" {int(np.sum(ms > 50))} over 50 ms"
        )
    finally:
        if driver is not None:
            driver.quit()
        shown.close()


if __name__ == "__main__":
    main()
