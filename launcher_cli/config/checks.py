"""Physical consistency checks that need more than one field (all reported at once)."""

from __future__ import annotations

import numpy as np

from launcher_cli.config.schema import Config, StructureTable, Vehicle

__all__ = ["physical_problems"]

_TOL_STATION = 1e-6  # m
_TOL_MASS = 0.01     # relative


def _table_mass(t: StructureTable) -> float:
    return float(np.trapezoid(t.mass_per_length_kg_m, t.station_m))


def vehicle_parts(v: Vehicle) -> list[tuple[tuple, str, float, float, StructureTable]]:
    """(config path, part name, forward, aft, structure) from nose to tail."""
    parts: list[tuple[tuple, str, float, float, StructureTable]] = []
    if v.fairing is not None:
        f = v.fairing.structure
        parts.append((("vehicle", "fairing"), "fairing", f.station_m[0], f.station_m[-1], f))
    if v.upper_module is not None:
        u = v.upper_module
        parts.append((("vehicle", "upper_module"), u.name, u.forward_station_m,
                      u.aft_station_m, u.structure))
    for i in reversed(range(len(v.stages))):
        s = v.stages[i]
        parts.append((("vehicle", "stages", i), s.name, s.forward_station_m, s.aft_station_m,
                      s.structure))
    return parts


def physical_problems(cfg: Config) -> list[tuple[tuple, str]]:
    v = cfg.vehicle
    out: list[tuple[tuple, str]] = []
    if v is None:
        return out
    parts = vehicle_parts(v)
    if not parts:
        out.append((("vehicle",), "the vehicle has no structural part (stages, upper_module "
                    "or fairing)"))
        return out
    names = [p[1] for p in parts]
    for n in set(names):
        if names.count(n) > 1:
            out.append((("vehicle",), f"two parts are named '{n}'"))
    for path, name, fwd, aft, table in parts:
        st = table.station_m
        if abs(st[0] - fwd) > _TOL_STATION or abs(st[-1] - aft) > _TOL_STATION:
            out.append((path + ("structure", "station_m"),
                        f"the structure of '{name}' spans {st[0]}..{st[-1]} m but the part "
                        f"spans {fwd}..{aft} m"))
    for (_, n0, _, aft0, _), (p1, n1, fwd1, _, _) in zip(parts, parts[1:], strict=False):
        if abs(fwd1 - aft0) > _TOL_STATION:
            what = "overlaps" if fwd1 < aft0 else "leaves a gap after"
            out.append((p1, f"'{n1}' starts at x = {fwd1} m and {what} '{n0}', which ends at "
                        f"x = {aft0} m (stations from the nose; the first stage listed is the "
                        "bottom one)"))
    x_min, x_max = parts[0][2], parts[-1][3]
    if x_min < 0:
        out.append((parts[0][0], "stations are measured from the nose tip: none may be < 0"))
    length = x_max

    def inside(x: float, path: tuple, what: str) -> None:
        if not (0.0 <= x <= length + _TOL_STATION):
            out.append((path, f"{what} at x = {x} m is outside the vehicle (0..{length} m)"))

    pm_by_part: dict[str, float] = {}
    for i, pm in enumerate(v.point_masses):
        if pm.part not in names and pm.part != "payload":
            out.append((("vehicle", "point_masses", i, "part"),
                        f"part '{pm.part}' is not one of {names + ['payload']}"))
        inside(pm.station_m, ("vehicle", "point_masses", i, "station_m"), f"point mass "
               f"'{pm.name}'")
        pm_by_part[pm.part] = pm_by_part.get(pm.part, 0.0) + pm.mass_kg
    if v.payload is not None:
        inside(v.payload.cg_station_m, ("vehicle", "payload", "cg_station_m"), "the payload CG")

    def mass_check(path: tuple, name: str, declared: float, table: StructureTable) -> None:
        total = _table_mass(table) + pm_by_part.get(name, 0.0)
        if abs(total - declared) > _TOL_MASS * declared:
            out.append((path, f"'{name}': the structure table and point masses add up to "
                        f"{total:.1f} kg but {declared} kg is declared (tolerance 1 %)"))

    for i, s in enumerate(v.stages):
        mass_check(("vehicle", "stages", i, "inert_mass_kg"), s.name, s.inert_mass_kg,
                   s.structure)
        if s.grain is not None:
            g = s.grain
            if not (s.forward_station_m - _TOL_STATION <= g.forward_station_m < g.aft_station_m
                    <= s.aft_station_m + _TOL_STATION):
                out.append((("vehicle", "stages", i),       # grain or stage extent
                            f"the grain {g.forward_station_m}..{g.aft_station_m} m must lie in "
                            f"the stage {s.forward_station_m}..{s.aft_station_m} m"))
    if v.upper_module is not None:
        u = v.upper_module
        mass_check(("vehicle", "upper_module", "dry_mass_kg"), u.name, u.dry_mass_kg,
                   u.structure)
        for i, t in enumerate(u.tanks):
            top = t.bottom_station_m - t.height_m
            if top < u.forward_station_m - _TOL_STATION or \
                    t.bottom_station_m > u.aft_station_m + _TOL_STATION:
                out.append((("vehicle", "upper_module", "tanks", i, "bottom_station_m"),
                            f"tank '{t.name}' spans x = {top:.3f}..{t.bottom_station_m} m, "
                            f"outside the upper module ({u.forward_station_m}.."
                            f"{u.aft_station_m} m)"))
        spans = sorted((t.bottom_station_m - t.height_m, t.bottom_station_m, i, t.name)
                       for i, t in enumerate(u.tanks))
        for (_, bottom0, i0, n0), (top1, _, i1, n1) in zip(spans, spans[1:], strict=False):
            if top1 < bottom0 - _TOL_STATION:
                # blamed on the one listed later (the earlier one is taken as placed)
                out.append((("vehicle", "upper_module", "tanks", max(i0, i1),
                             "bottom_station_m"),
                            f"tank '{n1}' (top at x = {top1:.3f} m) overlaps tank '{n0}' "
                            f"(bottom at x = {bottom0:.3f} m): two tanks cannot hold the "
                            "same volume"))
    if v.fairing is not None:
        mass_check(("vehicle", "fairing", "mass_kg"), "fairing", v.fairing.mass_kg,
                   v.fairing.structure)
    for key in ("grid_fins", "lateral_jets"):
        e = getattr(v.effectors, key)
        if e is not None:
            inside(e.station_m, ("vehicle", "effectors", key, "station_m"), key)
    for key, name in (("imu", "IMU"), ("rate_gyro", "rate gyro")):
        s = getattr(v.sensors, key)
        if s is not None:
            inside(s.station_m, ("vehicle", "sensors", key, "station_m"), key)
            if s.blend is not None:
                inside(s.blend.station_m, ("vehicle", "sensors", key, "blend", "station_m"),
                       f"the blended {name}")
    return out
