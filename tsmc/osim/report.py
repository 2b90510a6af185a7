"""What a conversion did: the report :func:`~tsmc.osim.convert.convert_osim` returns.

:class:`ConversionReport` lists what was converted, what was approximated (with its
errors) and what was dropped; :meth:`ConversionReport.summary` formats it for ``tsmc
convert --report``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tsmc.osim.bodies import LEAST_MASS, MIN_MOMENT
from tsmc.osim.functions import QuarticFit
from tsmc.osim.muscle_fit import ACTIVATIONS, N_LENGTHS, SPEEDS, MuscleFit


@dataclass(frozen=True)
class FitRecord:
    """One joint equality ``joint = poly(driver)``.

    Attributes:
        joint: MuJoCo joint set by the equality.
        driver: MuJoCo joint it depends on.
        source: What it represents (``"knee_r/translation1 SimmSpline"`` …).
        fit: The quartic and its largest error over the driver's range.
        unit: ``"m"`` or ``"rad"`` (unit of ``fit.max_error``).
    """

    joint: str
    driver: str
    source: str
    fit: QuarticFit
    unit: str


@dataclass(frozen=True)
class PathRecord:
    """One GeometryPath as a spatial tendon.

    Attributes:
        name: Force (and tendon) name.
        force_type: E.g. ``Thelen2003Muscle``.
        n_sites: Sites of the tendon.
        fitted_over: Coordinates over which fixed sites were fitted to OpenSim's path
            length (conditional/moving points); empty when every point is a PathPoint.
        max_error: Largest length error of that fit [m] (0 when not fitted).
        wraps: Wrap objects of the path.
    """

    name: str
    force_type: str
    n_sites: int
    fitted_over: tuple[str, ...]
    max_error: float
    wraps: tuple[str, ...]


@dataclass(frozen=True)
class ConversionReport:
    """What a conversion did.

    Attributes:
        source: The .osim file.
        model_name: OpenSim model name.
        version: OpenSimDocument version.
        bodies: Body names.
        coordinates: Coordinate names (MuJoCo joints of the same names).
        independent: Coordinates not set by a coupler.
        locked: Locked coordinates (fixed by equalities at their default values).
        dependent_joints: MuJoCo joints set by equalities (extra axes and coupled
            coordinates).
        scales: ``{coordinate: a}`` where the MuJoCo joint value is ``a · q``.
        fits: Every joint equality with its fit error.
        exact_moving: Report lines of paths whose moving points ride carrier bodies.
        approximations: Other changes (e.g. non-physical inertias made valid).
        markers: Marker names (sites).
        paths: Spatial tendons, one per force with a GeometryPath.
        actuators: ``{name: kind}`` of the MuJoCo actuators (``muscle``, ``general`` on a
            path, ``motor`` on a joint, ``site``), OpenSim names.
        length_ranges: ``{muscle: (min, max)}`` tendon length over the coordinate box [m]
            (MuJoCo's ``lengthrange`` starts later when the line ℓ(L) would go below 0.01).
        muscle_errors: ``{muscle: (max |ℓ - l_m/l0|, max 1 - cos α)}`` over the tendon's
            length range where 0.5 ≤ l_m/l0 ≤ 1.6 and L > ls: the normalised fibre length
            error of the rigid-tendon tangent line (the fit's start) and the relative
            force MuJoCo adds by ignoring pennation (see :mod:`tsmc.osim.muscles`).
        muscle_fits: Every muscle's fitted MuJoCo curves with its largest force error
            against OpenSim's equilibrium tendon force (:mod:`tsmc.osim.muscle_fit`).
        loop_constraints: ``"connect <name>"`` / ``"weld <name>"`` equalities.
        dropped: Components not converted.
        total_mass: [kg].
        seconds: Conversion wall time [s].
        least_mass: Moving bodies without mass in the file, given MuJoCo's least
            (:func:`tsmc.osim.bodies.give_least_mass`).
    """

    source: str
    model_name: str
    version: int
    bodies: tuple[str, ...]
    coordinates: tuple[str, ...]
    independent: tuple[str, ...]
    locked: tuple[str, ...]
    dependent_joints: tuple[str, ...]
    scales: dict[str, float]
    fits: tuple[FitRecord, ...]
    exact_moving: tuple[str, ...]
    approximations: tuple[str, ...]
    markers: tuple[str, ...]
    paths: tuple[PathRecord, ...]
    actuators: dict[str, str]
    length_ranges: dict[str, tuple[float, float]]
    muscle_errors: dict[str, tuple[float, float]]
    muscle_fits: tuple[MuscleFit, ...]
    loop_constraints: tuple[str, ...]
    dropped: tuple[str, ...]
    total_mass: float
    seconds: float
    least_mass: tuple[str, ...] = ()

    def max_fit_error(self, unit: str) -> float:
        """Largest fit error among equalities in ``unit`` (``"m"`` or ``"rad"``)."""
        return max((f.fit.max_error for f in self.fits if f.unit == unit), default=0.0)

    def summary(self) -> str:
        """Human-readable report: converted, approximated (with errors), dropped."""
        lines = [
            f"converted {self.source} (OpenSim model '{self.model_name}', version {self.version})",
            f"  bodies: {len(self.bodies)}, total mass {self.total_mass:.6g} kg",
            f"  coordinates: {len(self.coordinates)} ({len(self.independent)} independent, "
            f"{len(self.locked)} locked)",
            f"  dependent MuJoCo joints: {len(self.dependent_joints)}",
            f"  markers: {len(self.markers)}; paths (spatial tendons): {len(self.paths)}; "
            f"loop constraints: {len(self.loop_constraints)}",
        ]
        fitted = [p for p in self.paths if p.fitted_over]
        wrapped = [p for p in self.paths if p.wraps]
        if self.paths:
            worst = max((p.max_error for p in fitted), default=0.0)
            lines.append(
                f"  paths: {len(self.paths)} spatial tendons; {len(fitted)} with conditional/"
                f"moving points as fitted fixed sites or wrapping cylinders (max length error "
                f"{worst * 1e3:.3g} mm); {len(wrapped)} with wrap objects as wrapping geoms "
                f"(sphere/cylinder exact, ellipsoid/torus approximated; "
                f"{sum(d.startswith('Wrap') for d in self.dropped)} wraps dropped, see below)"
            )
        if self.actuators:
            kinds = [
                k for k in ("muscle", "general", "motor", "site") if k in self.actuators.values()
            ]
            counts = ", ".join(f"{sum(v == k for v in self.actuators.values())} {k}" for k in kinds)
            lines.append(f"  actuators: {len(self.actuators)} ({counts})")
        if self.muscle_errors:
            length = max(e[0] for e in self.muscle_errors.values())
            force = max(e[1] for e in self.muscle_errors.values())
            lines.append(
                "  approximated: rigid-tendon muscles, normalised fibre length linear in the "
                f"path length (tangent line: max error {length:.3g} l0 where 0.5 ≤ l_m/l0 ≤ "
                f"1.6); pennation ignored in the force direction (up to {force * 100:.3g} % "
                "more force there)"
            )
        lines.extend(self._muscle_fit_lines())
        approx = [f for f in self.fits if not f.fit.exact]
        if approx:
            lines.append("  approximated (quartic joint equalities, max error over the range):")
            for f in approx:
                shown = (
                    f"{f.fit.max_error * 1e3:.3g} mm"
                    if f.unit == "m"
                    else (f"{f.fit.max_error:.3g} rad")
                )
                lines.append(f"    {f.joint} = poly({f.driver})  [{f.source}]  {shown}")
        lines.extend(f"  exact: {line}" for line in self.exact_moving)
        lines.extend(f"  approximated: {a}" for a in self.approximations)
        if self.least_mass:
            lines.append(
                f"  moving bodies without mass, given {LEAST_MASS:g} kg and {MIN_MOMENT:g} "
                f"kg m^2 (MuJoCo refuses a massless one): {', '.join(self.least_mass)}"
            )
        for name, a in self.scales.items():
            lines.append(f"  joint '{name}' carries {a:.6g} × the coordinate (custom numeric)")
        if self.dropped:
            lines.append("  dropped: " + "; ".join(self.dropped))
        lines.append(f"  time: {self.seconds:.3f} s")
        return "\n".join(lines)

    def _muscle_fit_lines(self) -> list[str]:
        """The fitted muscle curves' force errors: a summary line, then one per muscle."""
        if not self.muscle_fits:
            return []
        errors = np.array([f.max_error for f in self.muscle_fits])
        defaults = np.array([f.default_error for f in self.muscle_fits])
        worst = self.muscle_fits[int(np.argmax(errors))]
        speeds = ", ".join(f"{v:g}" for v in SPEEDS)
        lines = [
            f"  muscle curves fitted to OpenSim's equilibrium tendon force ({N_LENGTHS} path "
            f"lengths x activations {', '.join(f'{a:g}' for a in ACTIVATIONS)} x speeds "
            f"{speeds} vmax l0/s): largest |error| per muscle median "
            f"{np.median(errors):.3g} F0, worst {errors.max():.3g} F0 ({worst.name}); "
            f"MuJoCo's default curves: median {np.median(defaults):.3g} F0, worst "
            f"{defaults.max():.3g} F0"
        ]
        for f in self.muscle_fits:
            lo, hi = self.length_ranges[f.name]
            lines.append(
                f"    {f.name}: {f.max_error:.3g} F0 at L = {f.at_length:.4g} m (range "
                f"{lo:.4g}-{hi:.4g} m), activation {f.at_activation:g}, speed "
                f"{f.at_speed:g} vmax l0/s (default curves {f.default_error:.3g} F0)"
            )
        return lines
