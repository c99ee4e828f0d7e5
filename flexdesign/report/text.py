"""Plain-text tables of a results dict, units on every number."""

from __future__ import annotations

from ..inputs import DOF_NAMES

STIFFNESS_UNITS = ["N/m", "N/m", "N/m", "N*m/rad", "N*m/rad", "N*m/rad"]


POOR = " (WARNING: on an element of Jacobian ratio < 0.05: the mesh's peak, not the part's)"


def vector(values, fmt: str = ".6g") -> str:
    """A vector as its numbers in parentheses, not a Python list: ``(0.001, -2.5e-07, 0)``."""
    return "(" + ", ".join(f"{float(v):{fmt}}" for v in values) + ")"


def summary(r: dict) -> str:
    m = r["mesh"]
    lines = [f"{r.get('name') or r['kind']}: {r['description']}",
             f"mesh: {m['elements']} {m['element']} elements, {m['nodes']} nodes, {m['dofs']} DOFs, "
             f"worst Jacobian ratio {m['worst_jacobian_ratio']:.3f}",
             f"material: {r['material']['name']}, mass {r['mass_kg']:.6g} kg"]
    lines += reference_lines(r)
    lines += stage_lines(r)
    lines += stress_lines(r)
    lines += mode_lines(r)
    from .nonlinear import lines as nonlinear_lines

    lines += nonlinear_lines(r)
    t = r["timing"]
    lines.append("timing: " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in t.items() if k.endswith("_s"))
                 + f" (solver {t.get('solver', 'dense (superelements)')}"
                 + (f", factor {t['factor_memory_predicted_gb']:.2f} GB" if t.get("factor_memory_predicted_gb") else "")
                 + ")")
    return "\n".join(lines)


def reference_lines(r: dict) -> list[str]:
    """Each reference's stiffness and displacement, each port's unit-stroke response, J."""
    lines = []
    for name, ref in r.get("references", {}).items():
        # what a designer means by "the stiffness along x": force per displacement with the other DOFs free
        # (1 / C_xx); the stiffness matrix's diagonal K_xx holds the others still, and is far stiffer
        along = [(1 / row[i] if row[i] else None) for i, row in enumerate(ref["compliance"])]
        held = [row[i] for i, row in enumerate(ref["stiffness"])]
        parts = [f"{d} {v:.6g} {u}" for d, v, u in zip(DOF_NAMES, along, STIFFNESS_UNITS) if v is not None]
        lines.append(f"reference {name} ({ref['coupling']}): stiffness along each DOF (others free, 1/C_ii) "
                     + (", ".join(parts) or "none (every DOF held)"))
        parts = [f"{d} {v:.6g}" for d, v in zip(DOF_NAMES, held) if v is not None]
        if parts:
            lines.append("  stiffness matrix diagonal (others held, K_ii): " + ", ".join(parts))
        disp = ref["displacement"]
        if r.get("stress", {}).get("loaded", any(disp)):  # a part without loads has nothing to show here
            lines.append("  displacement under the loads: " + ", ".join(
                f"{d} {v:.6g} {'m' if i < 3 else 'rad'}" for i, (d, v) in enumerate(zip(DOF_NAMES, disp))))
    for name, p in r.get("ports", {}).items():
        resp = "; ".join(f"{ref} " + " ".join(f"{v:.4g}" for v in vals) for ref, vals in p["response"].items())
        lines.append(f"port {name} (axis {vector(p['axis'], '.4g')}): actuator force "
                     f"{p['force_per_stroke_n_per_m']:.6g} N/m of stroke; per unit stroke (m/m, rad/m, "
                     f"x y z rx ry rz): {resp}")
    if "J" in r:
        lines.append("J (sensor reading per unit actuator displacement, m/m; rows " + ", ".join(r["J_rows"])
                     + "; columns " + ", ".join(r["J_columns"]) + "):")
        lines += ["  " + "  ".join(f"{v:+.6f}" for v in row) for row in r["J"]]
    return lines


def stress_lines(r: dict) -> list[str]:
    """Probes, the peak stress under the loads, a guider's figures, the closed forms."""
    lines = []
    for name, p in r.get("probes", {}).items():
        s = p["stress"]
        lines.append(f"probe {name}: displacement (x, y, z) {vector(p['displacement'])} m, "
                     f"sxx {s[0][0]:.6g} Pa, syy {s[1][1]:.6g} Pa, szz {s[2][2]:.6g} Pa, von Mises {p['von_mises_pa']:.6g} Pa")
    st = r["stress"]
    if st["loaded"]:
        sf = f", safety factor {st['safety_factor']:.3g}" if st["safety_factor"] else ""
        lines.append(f"max von Mises {st['max_von_mises_pa']:.6g} Pa at {vector(st['max_von_mises_location_m'], '.6g')} m{sf}"
                     + (POOR if st.get("at_poor_element") else ""))
    g = r.get("guidance")
    if g:
        gs = g["full_stroke"]
        ratios = ", ".join(f"{k} {v:.4g}" for k, v in g["stiffness_ratios"].items())
        mode = g.get("first_parasitic_mode") or {}
        lines.append(f"guidance: stiffness ratios (constraint / working) {ratios}; first parasitic mode "
                     + (f"{mode['frequency_hz']:.6g} Hz ({mode['label']})" if mode.get("frequency_hz") else
                        f"above {mode.get('above_hz')} Hz (none in the modes computed)" if mode else "not computed")
                     + f"; over the working range +- {vector(gs['pose_range'])} ({', '.join(gs['pose_dofs'])}; m, rad): peak von Mises "
                     f"{gs['max_von_mises_pa']:.4g} Pa" + (POOR if gs.get("at_poor_element") else ""))
    lines += fatigue_lines(r.get("fatigue"))
    lines += thermal_lines(r.get("thermal"))
    for name, a in r.get("analytic", {}).items():
        fe = f", FE {a['fe']:.6g} {a['unit']} (FE/analytic {a['fe_over_analytic']:.4f})" if a.get("fe") else ""
        lines.append(f"closed form {name}: {a['analytic']:.6g} {a['unit']}{fe}; {a['formula']}")
    return lines


def fatigue_lines(f: dict | None) -> list[str]:
    """The fatigue safety factor beside the yield one: the cycle, the data, the weakest hot spots."""
    if not f:
        return []
    if f["safety_factor"] is None:
        return [f"fatigue: not evaluated ({f.get('reason', 'no data')})"]
    c = f["cycle"]
    lines = [f"fatigue safety factor {f['safety_factor']:.3g} (Goodman, signed von Mises mean; cycle {c['min']:g} .. "
             f"{c['max']:g} of {c['of']}; Se {f['endurance_limit_pa'] / 1e6:.4g} MPa at {f['endurance_cycles']:.3g} "
             f"cycles, Sut {f['ultimate_strength_pa'] / 1e6:.4g} MPa; factors applied: {f['factors_applied']})"]
    if f.get("warning"):
        lines.append(f"  WARNING: {f['warning']}")
    for spot in f["hot_spots"][:3]:
        where = f"{spot['part']} " if spot.get("part") else ""
        lines.append(f"  hot spot {where}at {vector(spot['location_m'])} m: factor "
                     f"{spot['safety_factor']:.3g}, alternating {spot['alternating_von_mises_pa'] / 1e6:.4g} MPa, mean "
                     f"{spot['mean_signed_von_mises_pa'] / 1e6:+.4g} MPa")
    return lines


def thermal_lines(t: dict | None) -> list[str]:
    """The thermal drift: per kelvin (nm/K, nrad/K) and under the stated field, the sensors, the thermal stress."""
    if not t:
        return []
    nano_ = lambda v, d: f"{v * 1e9:+.4g} {'nm' if d < 3 else 'nrad'}"  # noqa: E731
    lines = [f"thermal (delta_t {t['delta_t_k']:g} K, gradient {vector(t['gradient_k_per_m'])} K/m; "
             f"alpha {t['material_thermal_expansion_per_k']:.4g} /K): peak thermal von Mises "
             f"{t['max_von_mises_pa'] / 1e6:.4g} MPa" + (f" in {t['max_von_mises_part']}" if t.get("max_von_mises_part") else "")
             + f" at {vector(t['max_von_mises_location_m'])} m (integration points "
             f"{t['max_von_mises_integration_points_pa'] / 1e6:.4g} MPa)"]
    if t.get("warning"):
        lines.append(f"  WARNING: {t['warning']}")
    for name, ref in t["references"].items():
        per_k = ", ".join(f"{d} {nano_(v, k)}/K" for k, (d, v) in enumerate(zip(DOF_NAMES, ref["drift_per_kelvin"])))
        stated = ", ".join(f"{d} {nano_(v, k)}" for k, (d, v) in enumerate(zip(DOF_NAMES, ref["displacement"])))
        lines.append(f"  {name}: drift per kelvin {per_k}; under the stated field {stated}")
    if t["sensors"]:
        lines.append("  sensors: " + ", ".join(f"{n} {s['reading_per_kelvin_m_per_k'] * 1e9:+.4g} nm/K "
                                               f"({s['reading_m'] * 1e9:+.4g} nm stated)" for n, s in t["sensors"].items()))
    c = t.get("centre")
    if c:
        lines.append(f"  thermal centre of {c['reference']}: " + (
            f"{vector(c['point_m'])} m" if c["point_m"] else f"none ({c['why']})")
            + f"; lateral drift at the reference {c['lateral_drift_at_reference_m_per_k'] * 1e9:.4g} nm/K")
    lines += [f"  assumes: {a}" for a in t["assumptions"]]
    return lines


def mode_lines(r: dict) -> list[str]:
    """The modes, their convergence estimates, a stage's superelements."""
    lines = []
    if r.get("modes"):
        lines.append("mode  frequency (Hz)  label  effective mass fraction (x y z rx ry rz)")
        for md in r["modes"]:
            fr = " ".join(f"{md['effective_mass_fraction'][d]:.3f}" for d in DOF_NAMES)
            lines.append(f"{md['mode']:>4}  {md['frequency_hz']:>14.6g}  {md['label']:>5}  {fr}")
    conv = r.get("convergence") or {}
    if conv and (why := no_estimate(conv)):
        lines.append(f"convergence: no estimate ({why})")
    if conv.get("note"):
        lines.append(f"convergence note: {conv['note']}")
    for name, c in conv.get("quantities", {}).items():
        flag = "converged" if c["converged"] else "NOT converged"
        how = (f"the parts' sum, most from the {c['dominant_part']}" if "dominant_part" in c
               else f"observed order {c['observed_order']}")
        lines.append(f"convergence {name}: {reported_value(conv, c):.6g} {c['unit']}, estimated error "
                     f"{100 * c['estimated_relative_error']:.2f} % ({flag}, {how})")
    se = r.get("superelements")
    if se:
        parts = "; ".join(f"{p['name']} {p['dofs']} DOFs -> {p['interface_dofs']} + {p['modes_kept']} modes"
                          + (f" (as {p['same_as']})" if p["same_as"] else " (cache)" if p["cache_hit"] else
                             f" ({p['seconds_to_reduce']:.1f} s)") for p in se["parts"])
        tr = se.get("truncation") or {}
        lines.append(f"superelements: {parts}" + (f"; first {tr['modes_checked']} modes move "
                     f"{100 * tr['change_with_half_the_part_modes']:.2g} % with half the part modes" if tr else ""))
    return lines


def reported_value(conv: dict, c: dict) -> float:
    """A convergence table's quantity at the reported mesh (a table from before ``value`` was written: by
    its ``reported_level``, 0 where the mesh was checked against finer ones)."""
    return c["value"] if "value" in c else c["values"][conv.get("reported_level", -1)]


def no_estimate(conv: dict | None) -> str | None:
    """Why a point's convergence check has no table (a study's level points failed: ``{"error": why}``, or were
    never computed), or None where it has one."""
    if conv and "quantities" in conv:
        return None
    return (conv or {}).get("error", "its levels were not computed")


def markdown(r: dict, source) -> str:
    """A short report of one analysis: the summary, and which figures are converged."""
    lines = [f"# {r.get('name') or r['kind']}", "", f"Description file: `{source}`  ",
             f"flexdesign {r['flexdesign_version']}, solver {r['timing'].get('solver', 'dense (superelements)')}", "", "```",
             summary(r), "```", ""]
    conv = r.get("convergence")
    if conv and (why := no_estimate(conv)):
        lines += ["## Mesh convergence", "", f"No estimate: {why}.", ""]
    elif conv:
        lines += ["## Mesh convergence", ""] + convergence_lines(conv)
    else:
        lines += ["Figures above are from a single mesh (run with `--convergence` for error estimates).", ""]
    return "\n".join(lines)


def convergence_lines(conv: dict) -> list[str]:
    """A convergence table as markdown lines: its method, then one table over three meshes, or (per part) the
    stage's summed estimates with each part's share, then each part's own table."""
    lines = [f"{conv['method']}; a figure is converged when its {conv['criterion']}.", ""]
    if conv.get("note"):
        lines += [f"Note: {conv['note']}.", ""]
    if "parts" not in conv:
        return lines + level_table(conv)
    lines += ["| quantity | reported | extrapolated | est. error | " + " | ".join(conv["parts"]) + " | |",
              "|---|---|---|---|" + "---|" * len(conv["parts"]) + "---|"]
    for name, c in conv["quantities"].items():
        ext, error, verdict = _estimate_cells(c)
        lines.append(f"| {name} ({c['unit']}) | {c['value']:.6g} | {ext} | {error} | "
                     + " | ".join(f"{100 * e:.2f} %" for e in c["by_part"].values()) + f" | {verdict} |")
    lines.append("")
    for part, t in conv["parts"].items():
        lines += [f"**The {part} meshed alone** (the other parts as reported):", ""] + level_table(t)
    return lines


def level_table(conv: dict) -> list[str]:
    """One convergence table over three meshes as markdown lines (a mesh at its floor is checked against two
    finer ones: the reported mesh is then the first column)."""
    heads = "reported | finer | finest" if conv.get("reported_level") == 0 else "coarse | medium | reported"
    dofs = " / ".join(str(lv["dofs"]) for lv in conv["levels"])
    lines = [f"DOFs {dofs}.", "", f"| quantity | {heads} | extrapolated | est. error | |", "|---|---|---|---|---|---|---|"]
    for name, c in conv["quantities"].items():
        v = [f"{x:.6g}" for x in c["values"]]
        lines.append(f"| {name} ({c['unit']}) | {v[0]} | {v[1]} | {v[2]} | " + " | ".join(_estimate_cells(c)) + " |")
    return lines + [""]


def _estimate_cells(c: dict) -> tuple[str, str, str]:
    """A quantity's extrapolated value, estimated error and verdict as a convergence table's cells."""
    return ("—" if c["extrapolated"] is None else f"{c['extrapolated']:.6g}",
            f"{100 * c['estimated_relative_error']:.2f} %", "converged" if c["converged"] else "**not converged**")


def _row(values, fmt="{:+.6f}"):
    return "  ".join(fmt.format(v) for v in values)


def stage_lines(r: dict) -> list[str]:
    """A stage's characterisation: M_S2P, J (beside the paper's), stiffnesses, coupling, full stroke."""
    if "M_S2P" not in r:
        return []
    paper = r.get("paper") or {}
    lines = ["M_S2P (pose " + ", ".join(r["M_S2P_rows"]) + " per sensor reading; m/m, rad/m = urad/um):"]
    lines += ["  " + _row(row) for row in r["M_S2P"]]
    if "J" in r:
        if paper.get("J"):
            lines.append("J, FE | paper (m/m):")
            lines += ["  " + _row(a) + "   |  " + _row(b) for a, b in zip(r["J"], paper["J"])]
    ws, cs = r["working_stiffness"], r["constraint_stiffness"]
    unit = lambda d: "N/m" if d in ("x", "y", "z") else "N*m/rad"  # noqa: E731
    lines.append("working stiffness: " + ", ".join(f"{d} {v:.6g} {unit(d)}" for d, v in ws.items())
                 + "; constraint stiffness: " + ", ".join(f"{d} {v:.6g} {unit(d)}" for d, v in cs.items()))
    lines.append("stiffness ratios (constraint / working): " + ", ".join(
        f"{k} {v:.4g}" for k, v in r["stiffness_ratios"].items()))
    if r.get("coupling"):
        for d, c in r["coupling"].items():
            motion = lambda k: "m" if k in ("x", "y", "z") else "rad"  # noqa: E731
            par = ", ".join(f"{k} {v:+.4g} {motion(k)}/{motion(d)}" for k, v in c["parasitic"].items())
            ratio = ", ".join(f"{d}:{k} {v:.4g}:1" for k, v in c["ratio"].items() if v)
            lines.append(f"coupling per unit commanded {d}: {par}" + (f"; {ratio}" if ratio else ""))
    fs = r.get("full_stroke")
    if fs:
        sf = f", safety factor {fs['safety_factor']:.3g}" if fs.get("safety_factor") else ""
        lines.append(f"full stroke (+- {fs['pose_range']} of {fs['pose_dofs']}): peak von Mises "
                     f"{fs['max_von_mises_pa']:.4g} Pa at {vector(fs['worst_corner']['location_m'])} m"
                     f"{sf}; actuator stroke {fs['actuator_stroke_needed_m']:.4g} m, force "
                     f"{fs['actuator_force_needed_n']:.4g} N")
    if paper.get("modes_hz"):
        lines.append("paper's modes (Hz): " + ", ".join(f"{k} {v}" for k, v in paper["modes_hz"].items()))
    return lines


def rom_lines(name: str, rom) -> list[str]:
    """What ``flexdesign rom`` prints: the coordinates, inputs, outputs, and its checks against the FE."""
    checks = rom.info["checks"]
    lines = [f"{name}: {rom.info['method']} ROM, {len(rom.interface_names)} interface DOFs + {rom.info['modes_kept']} "
             f"fixed-interface modes = {rom.n} coordinates (full model {rom.info['full_dofs']} DOFs)",
             "inputs: " + ", ".join(rom.input_names),
             f"outputs: {len(rom.output_names)} (" + ", ".join(rom.output_names[:8])
             + (", ..." if len(rom.output_names) > 8 else "") + ")",
             f"static gain vs {checks.get('against', 'the full FE')}: max relative difference "
             f"{checks['static_gain_relative_error']:.2e}",
             "mode  full FE (Hz)  ROM (Hz)  difference"]
    lines += [f"{row['mode']:>4}  {row['full_hz']:>12.6g}  {row['rom_hz']:>8.6g}  {100 * row['relative_error']:+.3f} %"
              for row in checks["frequencies"]]
    missed = checks["first_mode_outside_tolerance"]
    lines.append(f"first mode outside {100 * checks['frequency_tolerance']:.1f} %: "
                 + (f"mode {missed}" if missed else "none of those checked"))
    if rom.info.get("sample_time_s"):
        lines.append(f"discrete time: zero-order hold at {rom.info['sample_time_s']:g} s")
    return lines


def nano(coordinate: str) -> tuple[float, str]:
    """(scale, unit) a pose coordinate's small errors are printed in: nm for a length, nrad for an angle (rx...)."""
    return 1e9, "nrad" if coordinate.startswith("r") else "nm"


def budget_lines(b: dict, units: dict) -> list[str]:
    """The dynamic error budget as printed: per coordinate the budget's RMS beside the simulation's, each
    source's share, the expected peak and the noise floor (nm for lengths, nrad for angles)."""
    coords = list(b["rms"])
    sim = b.get("simulated", {})
    lines = ["dynamic error budget (true pose about the target; " + "; ".join(b["assumptions"][:1]) + "):",
             f"  {'':4} {'budget RMS':>11} {'simulated':>10} {'ratio':>6} {'exp. peak':>10} {'sim. peak':>10} "
             f"{'floor RMS':>10} {'floor peak':>10}  largest source"]
    for c in coords:
        k, unit = nano(c)
        s_rms, s_pk = sim.get("rms", {}).get(c), sim.get("peak", {}).get(c)
        top = max(b["share"], key=lambda src: b["share"][src][c])
        lines.append(f"  {c:4} {b['rms'][c] * k:>8.3g} {unit:<2} {_maybe(s_rms, k):>10} "
                     f"{(b['rms'][c] / s_rms if s_rms else float('nan')):>6.3f} {b['expected_peak'][c] * k:>10.3g} "
                     f"{_maybe(s_pk, k):>10} {b['noise_floor']['rms'][c] * k:>10.3g} "
                     f"{b['noise_floor']['expected_peak'][c] * k:>10.3g}  {top} {100 * b['share'][top][c]:.1f} %")
    lines += [f"  note: {a}" for a in b["assumptions"][1:]]
    return lines


def _maybe(value, scale: float) -> str:
    return "-" if value is None else f"{value * scale:.3g}"


def simulation_lines(m: dict, band_given: bool = False) -> list[str]:
    """What ``flexdesign simulate`` prints: tracking errors or settling times, commands, claims."""
    lines = []
    for window, peak in (m["max_tracking_error"] if "settling_time_s" not in m else {}).items():
        lines.append(f"tracking error {window}: max {peak:.4g} m, RMS {m['rms_tracking_error'][window]:.4g} m")
    for name, value in m.get("claim_values", {}).items():
        lines.append(f"claim {name}: {value:.4g} m")
    for axis, st in (m.get("settling_time_s") or {}).items():
        when = (f"{st * 1e3:.1f} ms" if st is not None else
                "never" if axis in m["stepped_axes"] or band_given else "(not stepped)")
        unit = "rad" if axis.startswith("r") else "m"
        lines.append(f"{axis}: settling time {when}, steady-state peak error {m['steady_state_peak_error'][axis]:.3g} "
                     f"{unit} (measured {m['steady_state_peak_error_measured'][axis]:.3g})")
    lines.append(f"peak command {m['peak_command']:.4g}, chattering {m['chattering']:.3g}")
    for claim, ok in m.get("claim_met", {}).items():
        lines.append(f"claim {claim}: {'met' if ok else 'NOT met'}")
    for claim, ok in m.get("claim_met_measured", {}).items():
        lines.append(f"claim {claim} as the sensors see it: {'met' if ok else 'NOT met'}")
    return lines
