"""The timing figure of a hardware-in-the-loop run (``amgc hil --out``: ``timing.png``)."""

from __future__ import annotations

import numpy as np


def plot_timing(result):
    """Histograms of the tick period and of the latency (state read → torque written) [µs],
    log-scaled counts, with p50/p99/max marked; the deadline (period) as a line."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    hil = result.meta.get("hil", {})
    dt_us = hil.get("dt_us", result.meta.get("dt", 1e-3) * 1e6)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
    for ax, key, title in ((axes[0], "hil_period_us", "period"), (axes[1], "hil_latency_us", "latency")):
        x = np.asarray(result.diagnostics.get(key, np.array([])), dtype=float)
        x = x[np.isfinite(x)]
        if x.size:
            hi = max(float(x.max()), dt_us * 1.2 if title == "period" else float(np.percentile(x, 99.9)) * 1.5)
            ax.hist(x, bins=np.linspace(0.0, hi, 200), color="C0" if title == "period" else "C1")
            for q, style in ((50, ":"), (99, "--")):
                v = float(np.percentile(x, q))
                ax.axvline(v, color="k", ls=style, lw=1, label=f"p{q} {v:.1f} µs")
            ax.axvline(float(x.max()), color="r", lw=1, label=f"max {x.max():.1f} µs")
        if title == "period":
            ax.axvline(dt_us, color="g", lw=1, alpha=0.6, label=f"dt {dt_us:.0f} µs")
        ax.set_yscale("log")
        ax.set_xlabel(f"{title} [µs]")
        ax.set_ylabel("ticks")
        ax.legend(fontsize=8)
    fig.suptitle(f"{result.meta.get('label', '')}: {hil.get('ticks', '?')} ticks,"
                 f" {hil.get('deadline_misses', '?')} deadline misses, {hil.get('safety_trips', '?')} safety trips")
    return fig
