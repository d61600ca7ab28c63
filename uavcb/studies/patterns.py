"""Beam patterns of the formations the methods fly on a mission, steered to each leg's BS.

The patterns, their cuts and metrics (-3 dB widths, peak side lobes) and maps are those of
:mod:`uavcb.physics.patterns`, drawn by :func:`uavcb.plotting.patterns.plot_beam_pattern`.
:func:`~uavcb.evaluate.mission_formations` gives the formation a method flies on each leg of a
mission: LAA or RAA (:func:`uavcb.runs.load_policy`) or a trained run's deterministic
policy (:func:`uavcb.runs.load_learner`), flown through :func:`uavcb.env.run_mission`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from uavcb.env.missions import MISSIONS, PAPER_MISSION
from uavcb.evaluate import MissionFormation, mission_formations
from uavcb.experiments.study import Study, StudyContext, TrainedRuns
from uavcb.physics.patterns import BeamPattern, beam_pattern
from uavcb.plotting.patterns import plot_beam_pattern
from uavcb.tables import Column, format_table
from uavcb.validation import InputError, check_choice, check_int

__all__ = [
    "PATTERNS",
    "PatternsConfig",
    "formation_pattern",
]


def formation_pattern(
    formation: MissionFormation, num_points: int | None = None, resolution: int = 401
) -> BeamPattern:
    """:func:`~uavcb.physics.patterns.beam_pattern` of a mission formation toward its leg's BS."""
    return beam_pattern(
        formation.positions_m,
        formation.weights,
        formation.bs_position_m,
        formation.scenario.channel.wavelength,
        num_points,
        resolution,
    )


# ----------------------------------------------------------------------------- the study


@dataclass(frozen=True, kw_only=True)
class PatternsConfig:
    """Whose formations, on which mission, at what resolution."""

    sources: tuple[str, ...] = ("laa", "raa")
    """``laa``, ``raa`` or run directories: each source's formation on every leg."""
    mission: str = PAPER_MISSION.name
    """The mission whose legs are drawn."""
    resolution: int = 401
    """Grid points per axis of the u-v and (theta, phi) maps."""

    def __post_init__(self) -> None:
        check_choice(self, "mission", MISSIONS)
        check_int(self, "resolution", minimum=16)
        if not self.sources:
            raise ValueError("sources must name at least one formation or run directory")


@dataclass(frozen=True)
class SourcePattern:
    """The pattern of one source's formation on one leg."""

    source: str
    """Names the source in file names: the formation (``laa``) or the run directory's name."""
    formation: MissionFormation
    pattern: BeamPattern


_PATTERN_COLUMNS = (
    Column("method", "method"),
    Column("leg", "leg"),
    Column("gain", "gain", 1.0, ".4f"),
    Column("cut", "axis"),
    Column("BS (deg)", "steer_deg", 1.0, ".3f"),
    Column("peak (deg)", "peak_deg", 1.0, ".3f"),
    Column("-3 dB width (deg)", "hpbw_deg", 1.0, ".4g"),
    Column("width as arc (deg)", "hpbw_arc_deg", 1.0, ".4g"),
    Column("PSL (dB)", "psl_db", 1.0, ".2f"),
    Column("PSL at (deg)", "psl_deg", 1.0, ".2f"),
)


_PATTERNS = PatternsConfig()


class Patterns(Study[PatternsConfig, list[SourcePattern]]):
    """The patterns study (module docstring)."""

    def compute(
        self, config: PatternsConfig, runs: TrainedRuns, context: StudyContext
    ) -> list[SourcePattern]:
        mission = MISSIONS[config.mission]
        names = [Path(source).name.lower() for source in config.sources]
        if len(set(names)) < len(names):
            raise InputError(f"sources must have distinct names (file names), got {names}")
        return [
            SourcePattern(
                name, formation, formation_pattern(formation, resolution=config.resolution)
            )
            for name, source in zip(names, config.sources, strict=True)
            for formation in mission_formations(source, mission)
        ]

    def write(self, result: list[SourcePattern], out_dir: Path) -> list[Path]:
        written: list[Path] = []
        for entry in result:
            formation, pattern = entry.formation, entry.pattern
            written.extend(
                plot_beam_pattern(
                    pattern,
                    out_dir / f"pattern_{entry.source}_leg{formation.leg}.png",
                    title=f"{formation.method} formation on leg {formation.leg}, steered to BS "
                    f"{formation.leg}: N = {formation.weights.numel()}, aperture "
                    f"{pattern.aperture_m:.2f} m = {pattern.aperture_m / pattern.wavelength_m:.1f} "
                    f"$\\lambda$, gain {pattern.gain:.3f}",
                )
            )
        return written

    def table(self, result: list[SourcePattern]) -> str:
        rows = [
            {
                "method": entry.formation.method,
                "leg": entry.formation.leg,
                "gain": entry.pattern.gain,
                "axis": cut.axis,
                "steer_deg": math.degrees(cut.steer_rad),
                "peak_deg": math.degrees(cut.peak_rad),
                "hpbw_deg": math.degrees(cut.hpbw_rad),
                "hpbw_arc_deg": math.degrees(cut.hpbw_arc_rad),
                "psl_db": cut.psl_db,
                "psl_deg": math.degrees(cut.psl_rad),
            }
            for entry in result
            for cut in (entry.pattern.theta_cut, entry.pattern.phi_cut)
        ]
        return "Beam patterns steered to each leg's BS (cuts through the BS direction):\n" + (
            format_table(rows, _PATTERN_COLUMNS)
        )


PATTERNS = Patterns(
    name="patterns",
    description="beam patterns |AF|^2 (dB) of each formation on each mission leg: cuts through "
    "the BS, -3 dB widths, side lobes, u-v maps (sources=[laa,raa,RUN_DIR])",
    presets={
        "tiny": PatternsConfig(sources=("laa",), resolution=41),
        "quick": _PATTERNS,
        "paper": _PATTERNS,
    },
)
"""Beam patterns of the mission formations."""
