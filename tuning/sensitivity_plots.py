"""Figures of a sensitivity study, one panel per output: a tornado chart of the local
elasticities, Sobol' S1 / ST bars with their bootstrap intervals, the Morris (mu*, sigma) plane.

Each drawn artist's ``gid`` names what it shows (``"<output>:<parameter>"`` for a bar or a
point), so a test can read the data back. Entries without a value (a refused index, an undefined
elasticity) are left out of the bars and named in the panel ("n/a: ...").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mjx_rider.plots import agg

S1_COLOR, ST_COLOR = "#1f77b4", "#d62728"


def _grid(n: int, width: float = 4.2, height: float = 2.8):
    plt = agg()
    cols = min(n, 3)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(width * cols, height * rows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return plt, fig, axes.ravel()


def _missing(ax, names) -> None:
    if names:
        ax.text(0.99, 0.02, "n/a: " + ", ".join(names), transform=ax.transAxes, ha="right",
                va="bottom", fontsize=6, color="0.4")


def _save(plt, fig, path: Path, title: str) -> Path:
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def tornado(path, outputs, params, elasticity, title: str) -> Path:
    """Horizontal bars of ``elasticity`` (K, D), per output sorted by magnitude."""
    plt, fig, axes = _grid(len(outputs), height=0.9 + 0.28 * len(params))
    for ax, o, e in zip(axes, outputs, np.asarray(elasticity), strict=False):
        ok = np.isfinite(e)
        order = [j for j in np.argsort(-np.abs(np.where(ok, e, 0.0))) if ok[j]][::-1]
        for k, j in enumerate(order):
            ax.barh(k, e[j], color=S1_COLOR if e[j] >= 0 else ST_COLOR, gid=f"{o}:{params[j]}")
        ax.set_yticks(range(len(order)), [params[j] for j in order], fontsize=7)
        ax.axvline(0.0, color="0.3", lw=0.6)
        ax.set_title(o, fontsize=8)
        ax.set_xlabel("elasticity d log y / d log p", fontsize=7)
        _missing(ax, [params[j] for j in range(len(params)) if not ok[j]])
    return _save(plt, fig, path, title)


def sobol_bars(path, outputs, params, indices: dict, title: str) -> Path:
    """S1 and ST per parameter with bootstrap intervals; ``indices[o]["full"]``."""
    plt, fig, axes = _grid(len(outputs), width=0.6 + 0.5 * len(params) + 2.0)
    x = np.arange(len(params))
    for ax, o in zip(axes, outputs, strict=False):
        f = indices[o]["full"]
        for key, conf, dx, color in (("S1", "S1_conf", -0.2, S1_COLOR),
                                     ("ST", "ST_conf", 0.2, ST_COLOR)):
            ok = np.isfinite(f[key])
            for j in np.flatnonzero(ok):
                ax.bar(x[j] + dx, f[key][j], 0.38, yerr=f[conf][j], color=color, capsize=2,
                       label=key if j == np.flatnonzero(ok)[0] else None,
                       gid=f"{o}:{params[j]}:{key}")
        ax.set_xticks(x, params, rotation=45, ha="right", fontsize=7)
        ax.axhline(0.0, color="0.3", lw=0.6)
        ax.set_ylim(min(-0.05, ax.get_ylim()[0]), max(1.05, ax.get_ylim()[1]))
        ax.set_title(o + (f"  [{indices[o]['flag']}]" if indices[o]["flag"] else ""),
                     fontsize=7)
        ax.legend(fontsize=7, frameon=False)
        _missing(ax, [params[j] for j in np.flatnonzero(~np.isfinite(f["ST"]))])
    return _save(plt, fig, path, title)


def morris_plane(path, outputs, params, indices: dict, title: str) -> Path:
    """(mu*, sigma) per parameter, mu* with its bootstrap interval; the lines sigma = mu* and
    sigma = 0.1 mu* part strongly nonlinear / interacting effects from nearly linear ones."""
    plt, fig, axes = _grid(len(outputs), height=3.2)
    for ax, o in zip(axes, outputs, strict=False):
        f = indices[o]["full"]
        ok = np.isfinite(f["mu_star"]) & np.isfinite(f["sigma"])
        for j in np.flatnonzero(ok):
            ax.errorbar(f["mu_star"][j], f["sigma"][j], xerr=f["mu_star_conf"][j], fmt="o",
                        ms=4, color=S1_COLOR, capsize=2, gid=f"{o}:{params[j]}")
            ax.annotate(params[j], (f["mu_star"][j], f["sigma"][j]), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")
        top = float(np.nanmax(np.r_[f["mu_star"][ok], f["sigma"][ok], 1e-12]))
        for slope, ls in ((1.0, "--"), (0.1, ":")):
            ax.plot([0, 1.1 * top], [0, 1.1 * top * slope], ls, color="0.5", lw=0.7)
        ax.set_xlim(0, 1.15 * top)
        ax.set_ylim(0, 1.15 * top)
        ax.set_xlabel("mu* (per unit range)", fontsize=7)
        ax.set_ylabel("sigma", fontsize=7)
        ax.set_title(o + (f"  [{indices[o]['flag']}]" if indices[o]["flag"] else ""),
                     fontsize=7)
        _missing(ax, [params[j] for j in np.flatnonzero(~ok)])
    return _save(plt, fig, path, title)
