"""The beam-pattern figure: two cuts through the BS (whole and zoomed on the main lobe) and two
maps (the lower hemisphere in u-v, a (theta, phi) window around the BS)."""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.ticker import MaxNLocator

from uavcb.physics.patterns import BeamPattern, PatternCut
from uavcb.plotting.figures import Row, gridded, new_figure, save_figure
from uavcb.plotting.style import PALETTE

__all__ = ["plot_beam_pattern"]


def _psl_text(psl_db: float) -> str:
    shown = 0.0 if abs(psl_db) < 0.05 else psl_db  # no "-0.0"
    return f"{shown:.1f} dB" + (" (grating lobe)" if psl_db > -0.5 else "")


def _cut_panels(full: Axes, zoom: Axes, cut: PatternCut, name: str, scale: float = 1.0) -> None:
    """One pattern cut over its whole range (with the BS and the PSL), and zoomed on the main
    lobe (with its -3 dB width); ``scale`` converts the zoom's width to an arc (legend)."""
    angle = [math.degrees(a) for a in cut.angle_rad]
    power = [float(p) for p in cut.power_db]
    steer = math.degrees(cut.steer_rad)
    low, high = (math.degrees(e) for e in cut.main_lobe_rad)
    hpbw = math.degrees(cut.hpbw_rad)
    psl = cut.psl_db
    full.plot(angle, power, color=PALETTE[0], linewidth=0.6, rasterized=True)
    for axes in (full, zoom):
        axes.axvline(
            steer, color=PALETTE[4], linewidth=1.0, linestyle="--", label=f"BS at {steer:.2f}°"
        )
        axes.set_ylabel(r"$|AF|^2 / (\sum I)^2$ (dB)")
        axes.set_xlabel(f"{name} (deg)")
    if math.isfinite(psl):
        psl_at = math.degrees(cut.psl_rad)
        full.plot(
            psl_at,
            psl,
            marker="v",
            color=PALETTE[1],
            markersize=7,
            linestyle="none",
            label=f"peak side lobe {_psl_text(psl)} at {psl_at:.1f}°",
        )
    full.set_xlim(angle[0], angle[-1])
    full.set_ylim(-40.0, 4.0)
    full.legend(loc="upper right", fontsize=7.5, framealpha=0.9)
    half = max(4.0 * hpbw, 0.05)
    window = [(a, p) for a, p in zip(angle, power, strict=True) if abs(a - steer) <= half]
    zoom.plot([a for a, _ in window], [p for _, p in window], color=PALETTE[0], linewidth=1.2)
    zoom.axhline(-3.0, color="0.4", linewidth=0.9, linestyle=":", label="-3 dB")
    arc = f" ({hpbw * scale:.3g}° of arc)" if abs(scale - 1.0) > 1e-3 else ""
    zoom.axvspan(
        low, high, color=PALETTE[2], alpha=0.25, label=f"main lobe, -3 dB width {hpbw:.3g}°{arc}"
    )
    zoom.set_xlim(max(steer - half, angle[0]), min(steer + half, angle[-1]))
    zoom.set_ylim(-30.0, 2.0)
    zoom.legend(loc="lower right", fontsize=7.5, framealpha=0.9)


def plot_beam_pattern(
    pattern: BeamPattern, png_path: str | Path, *, title: str | None = None
) -> tuple[Path, Path]:
    """Beam pattern of a steered formation in dB: two cuts (whole and zoomed), two maps.

    Args:
        pattern: the cuts (with their metrics), the u-v map of the lower hemisphere and the
            (theta, phi) map around the BS.
        png_path: where to save the PNG; the cuts go beside it as CSV (axis, angle_deg to
            1e-7 deg, power_db to 1e-4 dB).
        title: figure title.

    Returns:
        ``(png_path, csv_path)``.
    """
    figure = new_figure(15.5, 8.6)
    panels = figure.subplot_mosaic(
        [["theta", "phi", "uv"], ["theta_zoom", "phi_zoom", "local"]],
        width_ratios=(1.0, 1.0, 0.95),
    )
    for axes in panels.values():
        gridded(axes)
    cuts = {"theta": pattern.theta_cut, "phi": pattern.phi_cut}
    uv_map, local_map, phi_cut = pattern.uv_map, pattern.local_map, pattern.phi_cut
    arc = phi_cut.hpbw_arc_rad / max(phi_cut.hpbw_rad, 1e-300)
    _cut_panels(
        panels["theta"], panels["theta_zoom"], cuts["theta"], r"Polar angle $\theta$ at $\phi_{BS}$"
    )
    _cut_panels(panels["phi"], panels["phi_zoom"], phi_cut, r"Azimuth $\phi$ at $\theta_{BS}$", arc)
    panels["theta"].set_title(
        r"(a) $\theta$ cut through the BS ($\theta$ from zenith)", fontsize=10
    )
    panels["phi"].set_title(r"(b) $\phi$ cut through the BS", fontsize=10)
    panels["theta_zoom"].set_title("(d) main lobe of (a)", fontsize=10)
    panels["phi_zoom"].set_title("(e) main lobe of (b)", fontsize=10)
    u, v = uv_map.u, uv_map.v
    image = panels["uv"].imshow(
        uv_map.power_db,
        origin="lower",
        extent=(float(u[0]), float(u[-1]), float(v[0]), float(v[-1])),
        vmin=-30.0,
        vmax=0.0,
        cmap="viridis",
        interpolation="nearest",
        rasterized=True,
    )
    bs_u, bs_v = uv_map.bs_uv
    panels["uv"].plot(
        bs_u,
        bs_v,
        marker="x",
        color=PALETTE[4],
        markersize=10,
        markeredgewidth=2.2,
        linestyle="none",
        label="BS direction",
    )
    panels["uv"].set_aspect("equal")
    panels["uv"].grid(False)
    panels["uv"].set_xlabel(r"$u = \sin\theta\cos\phi$")
    panels["uv"].set_ylabel(r"$v = \sin\theta\sin\phi$")
    panels["uv"].set_title("(c) Lower hemisphere (toward the ground)", fontsize=10)
    panels["uv"].legend(loc="upper left", fontsize=7.5)
    theta = [math.degrees(t) for t in local_map.theta_rad]
    phi = [math.degrees(p) for p in local_map.phi_rad]
    panels["local"].imshow(
        local_map.power_db,
        origin="lower",
        extent=(phi[0], phi[-1], theta[0], theta[-1]),
        vmin=-30.0,
        vmax=0.0,
        cmap="viridis",
        aspect="auto",
        interpolation="nearest",
        rasterized=True,
    )
    theta_bs = math.degrees(pattern.theta_cut.steer_rad)
    phi_bs = (phi[0] + phi[-1]) / 2
    panels["local"].plot(
        phi_bs, theta_bs, marker="x", color=PALETTE[4], markersize=10, markeredgewidth=2.2
    )
    panels["local"].grid(False)
    panels["local"].xaxis.set_major_locator(MaxNLocator(6))
    panels["local"].set_xlabel(r"Azimuth $\phi$ (deg)")
    panels["local"].set_ylabel(r"Polar angle $\theta$ (deg)")
    panels["local"].set_title(r"(f) Around the BS ($\pm$3 half-power widths)", fontsize=10)
    figure.colorbar(
        image,
        ax=[panels["uv"], panels["local"]],
        label=r"$|AF|^2 / (\sum I)^2$ (dB)",
        shrink=0.8,
    )
    if title:
        figure.suptitle(title, fontsize=10.5)
    rows: list[Row] = [
        {"axis": axis, "angle_deg": round(math.degrees(a), 7), "power_db": round(float(p), 4)}
        for axis, cut in cuts.items()
        for a, p in zip(cut.angle_rad, cut.power_db, strict=True)
    ]
    return save_figure(figure, rows, png_path)
