"""Figures of a results file: the paper's figure 3 (true and estimated states) and figure 4
(rotor health, rho_hat and capability P over time), side by side in one image."""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from quadcap.airframe import STATES

_LABELS = {
    "phi": r"$\phi$ (rad)",
    "theta": r"$\theta$ (rad)",
    "psi": r"$\psi$ (rad)",
    "h": "$h$ (m)",
    "p": "$p$ (rad/s)",
    "q": "$q$ (rad/s)",
    "r": "$r$ (rad/s)",
    "v_h": "$v_h$ (m/s)",
}


def _events(ax, summary: dict) -> None:
    for key, style, label in (
        ("fault_onset", ("0.5", ":"), "fault onset"),
        ("p_zero_time", ("tab:red", "--"), "P = 0"),
        ("altitude_error_time", ("tab:purple", "-."), "|h error| > 1 m"),
        ("crash_time", ("black", "-"), "crash"),
    ):
        t = summary.get(key)
        if t is not None:
            ax.axvline(t, color=style[0], linestyle=style[1], linewidth=0.9, label=label)


def plot_results(results: str | Path, output: str | Path) -> Path:
    """Writes the figure of `results` (an HDF5 file of `quadcap simulate`) to `output`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(results, "r") as f:
        try:
            t = f["time"][()]
            x, x_hat = f["truth/x"][()], f["estimate/x"][()]
            k, k_hat = f["truth/k"][()], f["estimate/k"][()]
            p = f["assessment/P"][()]
            rho_fit = f["assessment/rho_hat_fit"][()]
            rho_exact = f["assessment/rho_hat_exact"][()]
            rho_true = f["assessment/rho_true"][()]
            rho_units = f["assessment/rho_true"].attrs.get("units", "")
            measure = f["assessment"].attrs.get("measure", "")
        except KeyError as exc:
            raise ValueError(f"{results}: not a quadcap simulate results file ({exc})") from None
        summary = json.loads(f.attrs.get("summary", "{}"))

    fig = plt.figure(figsize=(16, 9), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=[2, 1.15])  # type: ignore[misc]
    left.suptitle("States: truth and EKF estimate (paper fig. 3)")
    axes = left.subplots(4, 2, sharex=True)
    for i, name in enumerate(STATES):
        ax = axes[i % 4, i // 4]
        ax.plot(t, x_hat[:, i], color="tab:orange", linewidth=0.8, label="estimate")
        ax.plot(t, x[:, i], color="tab:blue", linewidth=1.2, label="truth")
        _events(ax, summary)
        ax.set_ylabel(_LABELS[name])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")

    right.suptitle("Assessment (paper fig. 4)")
    ax_p, ax_rho, ax_k = right.subplots(3, 1, sharex=True)
    ax_p.plot(t, p, color="tab:red")
    ax_p.set_ylabel("capability P")
    ax_p.set_ylim(-0.05, 1.05)
    _events(ax_p, summary)
    ax_p.legend(loc="upper right", fontsize=8)
    ax_rho.plot(
        t, rho_fit, color="tab:olive", linewidth=0.9, linestyle="--", label=r"$\hat\rho$ fit"
    )
    ax_rho.plot(t, rho_exact, color="tab:green", linewidth=0.9, label=r"$\hat\rho$ exact")
    ax_rho.plot(t, rho_true, color="black", linewidth=1.2, label=r"$\rho$(k) true")
    ax_rho.axhline(0.0, color="0.6", linewidth=0.6)
    ax_rho.set_ylabel(f"{measure} margin")
    ax_rho.legend(loc="upper right", fontsize=8, title=str(rho_units)[:40], title_fontsize=7)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i in range(k.shape[1]):
        c = colors[i % len(colors)]
        ax_k.plot(t, k_hat[:, i], color=c, linewidth=0.8, alpha=0.8, label=rf"$\hat k_{i + 1}$")
        ax_k.plot(t, k[:, i], color=c, linewidth=1.5, linestyle="--")
    ax_k.set_ylabel("rotor health k (dashed: truth)")
    ax_k.set_ylim(-0.05, 1.1)
    ax_k.set_xlabel("t (s)")
    ax_k.legend(loc="lower left", fontsize=8, ncol=min(k.shape[1], 4))
    for ax in (ax_p, ax_rho, ax_k):
        ax.grid(alpha=0.3)
    output = Path(output)
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
