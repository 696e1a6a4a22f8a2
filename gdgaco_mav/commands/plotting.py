"""Pictures for the commands (matplotlib, Agg backend). Plotting lives here, never in the core.

Every writer renders to a temporary file beside the target and renames it, so a failed or
interrupted plot never leaves a half-written PNG.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from gdgaco_mav.errors import UsageError


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure_atomic(fig: Any, out: str | os.PathLike[str], *, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG to ``out`` atomically (temporary file + rename); closes the figure."""
    from gdgaco_mav.fileio import atomic_write

    plt = _pyplot()
    try:
        return atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"), error=UsageError,
                            what="--plot")
    finally:
        plt.close(fig)


def hillshade(elevation_m: np.ndarray, resolution_m: float, *, azimuth_deg: float = 315.0,
              altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian hillshade in [0, 1] (row 0 north), sun from ``azimuth_deg`` clockwise from north."""
    z = elevation_m.astype(np.float64)
    dz_dy_rows, dz_dx = np.gradient(z, resolution_m) if min(z.shape) > 1 else (np.zeros_like(z),) * 2
    dz_dy = -dz_dy_rows  # rows run southwards
    az = np.radians(azimuth_deg)
    alt = np.radians(altitude_deg)
    # surface normal (-dz/dx, -dz/dy, 1); sun vector (sin az cos alt, cos az cos alt, sin alt)
    sx, sy, sz = np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)
    shade = (-dz_dx * sx - dz_dy * sy + sz) / np.sqrt(1.0 + dz_dx**2 + dz_dy**2)
    return np.clip(shade, 0.0, 1.0)


def plot_terrain(terrain: Any, blocked: np.ndarray | None, out: str | os.PathLike[str], *,
                 title: str = "", blocked_label: str = "non-traversable", show_voids: bool = True) -> Path:
    """Hillshaded elevation with ``blocked`` cells overlaid in red (and filled voids outlined in
    cyan when ``show_voids``); axes in local metres."""
    plt = _pyplot()
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    x0, y0, x1, y1 = terrain.bounds_local
    extent = (x0, x1, y0, y1)
    fig, ax = plt.subplots(figsize=(8, 7))
    z = terrain.elevation_m
    im = ax.imshow(z, cmap="terrain", extent=extent, origin="upper", interpolation="nearest")
    shade = hillshade(z, terrain.resolution_m)
    ax.imshow(shade, cmap="gray", extent=extent, origin="upper", alpha=0.35, interpolation="bilinear")
    handles = []
    if blocked is not None and blocked.any():
        ax.imshow(np.where(blocked, 1.0, np.nan), cmap=ListedColormap(["red"]), extent=extent,
                  origin="upper", alpha=0.6, interpolation="nearest", vmin=0, vmax=1)
        handles.append(Patch(color="red", alpha=0.6, label=f"{blocked_label} ({blocked.mean():.1%})"))
    if show_voids:
        handles += draw_voids(ax, terrain)
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    fig.colorbar(im, ax=ax, label="elevation (m AMSL)", shrink=0.85)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")
    fig.tight_layout()
    return save_figure_atomic(fig, out)


def draw_voids(ax, terrain) -> list:
    """Outline the filled DEM voids (cyan) of ``terrain``'s grid; the legend handle, if any."""
    import numpy as np
    from matplotlib.patches import Patch

    vm = getattr(terrain, "void_mask", None)
    if vm is None or not vm.any():
        return []
    x0, _, _, y1 = terrain.bounds_local
    ny, nx = vm.shape
    xc = x0 + (np.arange(nx) + 0.5) * terrain.resolution_m  # contour at cell centres
    yc = y1 - (np.arange(ny) + 0.5) * terrain.resolution_m
    if min(ny, nx) >= 2:
        ax.contour(xc, yc, vm.astype(float), levels=[0.5], colors="cyan", linewidths=0.8)
    rr, cc = np.nonzero(vm)
    ax.plot(xc[cc], yc[rr], "s", markersize=1.5, color="cyan", linestyle="")  # single cells show too
    return [Patch(facecolor="none", edgecolor="cyan", label=f"filled voids ({int(vm.sum())} cells)")]
