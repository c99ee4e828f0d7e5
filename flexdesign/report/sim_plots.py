"""Pictures of a closed-loop run: pose against time with the accuracy band (as the papers' figures
10-12), and the tracking error against time."""

from __future__ import annotations

import numpy as np

LABELS = (("z", 1e6, "um"), ("theta_x", 1e6, "urad"), ("theta_y", 1e6, "urad"))
LABELS_XYZ = (("x", 1e6, "um"), ("y", 1e6, "um"), ("z", 1e6, "um"))  # the 3-PUU platform


def pose_plot(trace, path, target=None, band=None, title="", labels=LABELS):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, dpi=110)
    for i, (ax, (name, scale, unit)) in enumerate(zip(axes, labels)):
        ax.plot(trace.t, trace.pose_measured[:, i] * scale, color="0.7", lw=0.6, label="measured")
        ax.plot(trace.t, trace.pose[:, i] * scale, color="C0", lw=1.0, label="true")
        ax.plot(trace.t, trace.reference[:, i] * scale, color="k", ls="--", lw=0.8, label="reference")
        if target is not None and band is not None and band[i] is not None:
            ax.axhspan((target[i] - band[i]) * scale, (target[i] + band[i]) * scale, color="C2", alpha=0.15,
                       label="band")
        ax.set_ylabel(f"{name} ({unit})")
    axes[0].legend(fontsize=7, loc="lower right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def error_plot(trace, path, title="", labels=LABELS):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5), dpi=110)
    for i, (name, scale, unit) in enumerate(labels):
        ax.semilogy(trace.t, np.abs(trace.pose[:, i] - trace.reference[:, i]) * scale + 1e-12,
                    lw=0.7, label=f"|error {name}| ({unit})")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


TRACE_HEADER = ("t_s,ref_z_m,ref_rx_rad,ref_ry_rad,z_m,rx_rad,ry_rad,z_meas_m,rx_meas_rad,ry_meas_rad,"
                "x1_m,x2_m,x3_m,v1_m_s,v2_m_s,v3_m_s,u1,u2,u3")
TRACE_HEADER_XYZ = ("t_s,ref_x_m,ref_y_m,ref_z_m,x_m,y_m,z_m,x_meas_m,y_meas_m,z_meas_m,"
                    "i1_A,i2_A,i3_A,di1_A_s,di2_A_s,di3_A_s,V1_V,V2_V,V3_V")


def write_simulation(folder, name: str, trace, m: dict):
    """``metrics.json``, ``trace.csv`` (SI, units in the header), ``pose.png`` and ``error.png`` in ``folder``;
    with a dynamic error budget (``trace.info["budget"]``), ``budget.png`` and ``budget.csv`` too."""
    from pathlib import Path

    from ..io.output import write_json

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / "metrics.json", m)
    data = np.column_stack([trace.t, trace.reference, trace.pose, trace.pose_measured, trace.actuator,
                            trace.actuator_speed, trace.command])
    axes = m.get("simulation", {}).get("coordinates", ["z", "rx", "ry"])
    xyz = axes == ["x", "y", "z"]
    np.savetxt(folder / "trace.csv", data, delimiter=",", header=TRACE_HEADER_XYZ if xyz else TRACE_HEADER,
               comments="", fmt="%.9e")
    labels = LABELS_XYZ if xyz else LABELS
    if "band" in m:
        bands = [m["band"][a] for a in axes]
        pose_plot(trace, folder / "pose.png", target=np.asarray(m["target"]), band=bands, title=f"{name}: pose")
    else:
        pose_plot(trace, folder / "pose.png", title=f"{name}: pose", labels=labels)
    error_plot(trace, folder / "error.png", title=f"{name}: tracking error", labels=labels)
    budget = trace.info.get("budget")
    if budget is not None:
        budget_plot(budget, folder / "budget.png", title=f"{name}: dynamic error budget")
        write_budget_csv(budget, folder / "budget.csv")
    if xyz:
        contour_plot(trace, folder / "contour.png", title=f"{name}: contour")


def budget_plot(budget, path, title=""):
    """Per coordinate, the cumulative RMS of each source's error and the total over frequency (log), the
    simulated RMS and the noise floor as lines: where in the spectrum the error comes from."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .text import nano

    f = budget.frequencies_hz
    cum = budget.cumulative_rms()
    total = budget.cumulative_total()
    fig, axes = plt.subplots(1, len(budget.coordinates), figsize=(4.2 * len(budget.coordinates), 3.6), dpi=110)
    for i, (ax, c) in enumerate(zip(np.atleast_1d(axes), budget.coordinates)):
        k, unit = nano(c)
        for (src, values), style in zip(cum.items(), ("-", "--", ":", "-.") * 4):
            ax.semilogx(f[1:], values[1:, i] * k, style, lw=0.9, label=src)
        ax.semilogx(f[1:], total[1:, i] * k, "k", lw=1.6, label="total")
        ax.axhline(budget.floor[i] * k, color="grey", lw=0.8, ls="--", label="noise floor (measured)")
        ax.set_xlabel("frequency (Hz)"), ax.set_ylabel(f"cumulative RMS of {c} error ({unit})")
        ax.grid(True, which="both", lw=0.3)
    np.atleast_1d(axes)[0].legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_budget_csv(budget, path):
    """One-sided PSD of each source's error per coordinate (SI^2/Hz), frequency first."""
    names = [f"{c}.{src} (SI^2/Hz)" for src in budget.spectra for c in budget.coordinates]
    data = np.column_stack([budget.frequencies_hz] + [psd for psd in budget.spectra.values()])
    np.savetxt(path, data, delimiter=",", header="frequency_hz," + ",".join(names), comments="", fmt="%.6e")


def contour_plot(trace, path, title=""):
    """The 3-D contour, reference and true (as the Xiao & Li figures 4-5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(5.5, 5), dpi=110)
    ax = fig.add_subplot(projection="3d")
    ax.plot(*(trace.reference.T * 1e6), "k--", lw=0.7, label="reference")
    ax.plot(*(trace.pose.T * 1e6), "C0", lw=0.9, label="true")
    ax.set_xlabel("x (um)"), ax.set_ylabel("y (um)"), ax.set_zlabel("z (um)")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
