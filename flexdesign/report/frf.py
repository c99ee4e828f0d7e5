"""``flexdesign rom ... --bode DIR``: the ROM's frequency responses from every input to every output (PNG and
CSV: magnitude in the output's unit per the input's, phase in degrees), beside the harmonic response of the
model it was reduced from at a few frequencies, so a user sees where the ROM stops being right; the ROM's
resonances marked.  ``bode.png`` is the overview (the sensors and the pose first, at most MAX_PANELS pairs);
``bode_<input>.png`` one figure per input with every output whose response reaches NEGLIGIBLE of that input's
largest (the others are said, and are in the CSV)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

GRID_POINTS = 400
REFERENCE_POINTS = 6
MAX_PANELS = 12  # outputs x inputs drawn; the CSV has every pair
NEGLIGIBLE = 1e-9  # an output whose peak response is below this of its input's largest is not drawn
MAX_ROWS = 16  # outputs in one input's figure (the largest responses first)


def _unit(name: str, output: bool) -> str:
    last = name.split(".")[-1]
    if output:
        return "rad" if last in ("rx", "ry", "rz") else "m"
    return {"force": "N", "moment": "N*m", "displacement": "m"}.get(last, "1")


def _outputs_drawn(rom) -> list[int]:
    """A stage's sensors and pose first (what a controller sees), then the rest, at most MAX_PANELS pairs."""
    names = rom.output_names
    first = [names.index(n) for n in rom.info.get("sensor_outputs", []) + rom.info.get("pose_outputs", []) if n in names]
    rest = [k for k in range(len(names)) if k not in first]
    keep = max(1, MAX_PANELS // max(1, len(rom.input_names)))
    return (first + rest)[:keep]


def _away_from_modes(f: np.ndarray, modes: np.ndarray, gap: float = 0.1) -> np.ndarray:
    """Each frequency moved to the nearest point at least ``gap`` (relative) from every mode."""
    out = []
    for fk in f:
        for _ in range(20):
            near = modes[np.abs(modes / fk - 1) < gap]
            if not len(near):
                break
            fk = near[0] * (1 - 1.5 * gap) if fk < near[0] else near[-1] * (1 + 1.5 * gap)
        out.append(fk)
    return np.array(out)


def _harmonic(rom, f_ref, progress=None):
    """The reduced-from model's harmonic responses at ``f_ref`` (Hz): one complex factorisation each, the
    slow part of ``--bode`` on a large model, counted on ``progress``."""
    if rom.reference is None:
        return None
    if progress is not None:
        progress.start(len(f_ref), unit="harmonic solves of the full model")
    out = []
    for fk in f_ref:
        out.append(rom.reference(np.array([2 * np.pi * fk])))
        if progress is not None:
            progress.advance(note=f"{fk:.4g} Hz")
    if progress is not None:
        progress.close()
    return np.concatenate(out, axis=-1)


def write_bode(rom, folder: Path, progress=None) -> str:
    # long: the figure's panels, frf.csv and the reference points are written from the same arrays in one pass
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    modes = rom.frequencies_hz()
    positive = modes[modes > 0]
    f_lo = 0.1 * (positive[0] if len(positive) else 1.0)
    checked = [r["full_hz"] for r in rom.info.get("checks", {}).get("frequencies", [])]
    f_hi = 2.0 * max(checked + [positive[min(len(positive) - 1, 5)] if len(positive) else 10.0])
    f = np.geomspace(f_lo, f_hi, GRID_POINTS)
    G = rom.frequency_response(2 * np.pi * f)
    f_ref = _away_from_modes(np.geomspace(f_lo * 2, f_hi / 1.2, REFERENCE_POINTS), positive)
    G_ref = _harmonic(rom, f_ref, progress)
    with open(folder / "frf.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frequency_hz"] + [f"{o}/{i} {kind}" for o in rom.output_names for i in rom.input_names
                                       for kind in ("magnitude", "phase_deg")])
        for k, fk in enumerate(f):
            w.writerow([f"{fk:.9g}"] + [v for a in range(len(rom.output_names)) for b in range(len(rom.input_names))
                                        for v in (f"{abs(G[a, b, k]):.9g}", f"{np.degrees(np.angle(G[a, b, k])):.6g}")])
    worst = None
    if G_ref is not None:
        with open(folder / "frf_reference.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["frequency_hz", "model"] + [f"{o}/{i} {kind}" for o in rom.output_names for i in rom.input_names
                                                    for kind in ("magnitude", "phase_deg")])
            for k, fk in enumerate(f_ref):
                w.writerow([f"{fk:.9g}", rom.reference.label] + [
                    v for a in range(len(rom.output_names)) for b in range(len(rom.input_names))
                    for v in (f"{abs(G_ref[a, b, k]):.9g}", f"{np.degrees(np.angle(G_ref[a, b, k])):.6g}")])
        # the ROM as the reference is damped (undamped when it has modal damping, which the FE lacks)
        from dataclasses import replace
        undamped = rom if rom.info.get("rayleigh_alpha_beta") else replace(rom, Dm=0 * rom.Dm)
        G_at = undamped.frequency_response(2 * np.pi * f_ref)
        scale = np.abs(G_ref).max(axis=(0, 1))
        worst = np.abs(G_at - G_ref).max(axis=(0, 1)) / np.where(scale > 0, scale, 1.0)
    outs = _outputs_drawn(rom)
    n_in = len(rom.input_names)
    fig, axes = plt.subplots(2 * len(outs), n_in, figsize=(3.2 * n_in, 2.6 * len(outs)), dpi=90, squeeze=False,
                             sharex=True)
    for r, a in enumerate(outs):
        for b in range(n_in):
            mag, ph = axes[2 * r, b], axes[2 * r + 1, b]
            mag.loglog(f, np.abs(G[a, b]), lw=0.9, label="ROM")
            ph.semilogx(f, np.degrees(np.angle(G[a, b])), lw=0.9)
            if G_ref is not None:
                mag.loglog(f_ref, np.abs(G_ref[a, b]), "ko", ms=3, label="FE")
                ph.semilogx(f_ref, np.degrees(np.angle(G_ref[a, b])), "ko", ms=3)
            for fm in positive[positive <= f_hi]:
                mag.axvline(fm, color="0.8", lw=0.5, ls=":")
            mag.set_title(f"{rom.output_names[a]} / {rom.input_names[b]}", fontsize=7)
            mag.set_ylabel(f"{_unit(rom.output_names[a], True)}/{_unit(rom.input_names[b], False)}", fontsize=7)
            ph.set_ylabel("deg", fontsize=7)
            for ax in (mag, ph):
                ax.tick_params(labelsize=6)
                ax.grid(alpha=0.3, which="both")
    for b in range(n_in):
        axes[-1, b].set_xlabel("frequency (Hz)", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"{rom.info.get('name', 'rom')}: frequency responses\nline: ROM; dots: "
                 f"{rom.reference.label if rom.reference is not None else 'no reference'}; dotted: ROM modes", fontsize=8)
    fig.tight_layout()
    fig.savefig(folder / "bode.png")
    plt.close(fig)
    per_input = [_input_figure(rom, f, G, f_ref, G_ref, positive[positive <= f_hi], b, folder) for b in range(n_in)]
    line = f"wrote {folder / 'bode.png'}, one figure per input (bode_<input>.png) and {folder / 'frf.csv'}"
    dropped = [f"{rom.input_names[b]}: {', '.join(names)}" for b, names in enumerate(per_input) if names]
    if dropped:
        line += f"; not drawn (below {NEGLIGIBLE:g} of the input's largest response, or past {MAX_ROWS} rows): " \
                + "; ".join(dropped)
    if worst is not None:
        line += ("; ROM against " + rom.reference.label + ": max relative difference "
                 + ", ".join(f"{d:.2g} at {fk:.4g} Hz" for d, fk in zip(worst, f_ref)))
    return line


def _input_figure(rom, f, G, f_ref, G_ref, modes, b: int, folder: Path) -> list[str]:
    """``bode_<input>.png``: input ``b`` to every output that is not negligible, a row each (magnitude, phase),
    the largest responses first; returns the outputs left out."""
    import matplotlib.pyplot as plt

    peak = np.abs(G[:, b]).max(axis=1)
    order = [a for a in np.argsort(-peak) if peak[a] >= NEGLIGIBLE * peak.max()] if peak.max() > 0 else []
    drawn = order[:MAX_ROWS]
    left = [rom.output_names[a] for a in range(len(peak)) if a not in drawn]
    if not drawn:
        return left
    fig, axes = plt.subplots(len(drawn), 2, figsize=(10, 2.1 * len(drawn) + 0.8), dpi=100, squeeze=False, sharex=True)
    for row, a in enumerate(drawn):
        mag, ph = axes[row]
        mag.loglog(f, np.abs(G[a, b]), lw=1.2, label="ROM")
        ph.semilogx(f, np.degrees(np.angle(G[a, b])), lw=1.2)
        if G_ref is not None:
            mag.loglog(f_ref, np.abs(G_ref[a, b]), "ko", ms=4, label=rom.reference.label)
            ph.semilogx(f_ref, np.degrees(np.angle(G_ref[a, b])), "ko", ms=4)
        for fm in modes:
            mag.axvline(fm, color="0.8", lw=0.6, ls=":")
        unit = f"{_unit(rom.output_names[a], True)}/{_unit(rom.input_names[b], False)}"
        mag.set_ylabel(f"{rom.output_names[a]}\n({unit})", fontsize=9)
        ph.set_ylabel("phase (deg)", fontsize=9)
        for ax in (mag, ph):
            ax.tick_params(labelsize=8)
            ax.grid(alpha=0.3, which="both")
    for ax in axes[-1]:
        ax.set_xlabel("frequency (Hz)", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{rom.info.get('name', 'rom')}: response to {rom.input_names[b]} (dotted: ROM modes)", fontsize=10)
    fig.tight_layout()
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in rom.input_names[b])
    fig.savefig(folder / f"bode_{safe}.png")
    plt.close(fig)
    return left
