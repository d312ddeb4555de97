"""Figures of one run, drawn from its stored time series (never from a simulation).

The paper's figures: outputs (Fig. 4 / 7), residual norms with thresholds (Fig. 5 / 8, on a log
axis so that a threshold of 0.005 stays visible under a peak of 0.1) and the reconfiguration
(Fig. 6 / 9). Angles in degrees on every axis, labelled with units; every run against time,
linear runs also with the iteration on a second axis (the paper counts iterations).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

__all__ = ["plot_outputs", "plot_residuals", "plot_reconfiguration", "write_run_figures", "write_run_folder",
           "to_display",
           "iteration_axis", "RAD2DEG"]

RAD2DEG = 180.0 / np.pi


def to_display(column: str, values: np.ndarray) -> tuple[np.ndarray, str]:
    """Convert a stored column (rad, rad/s) to what a plot shows (deg, deg/s) with its unit."""
    if column.endswith("_rad_s"):
        return values * RAD2DEG, "deg/s"
    if column.endswith("_rad"):
        return values * RAD2DEG, "deg"
    return values, "-"


def _name_of(col: str, prefix: str) -> str:
    base = col[len(prefix):]
    for suf in ("_rad_s", "_rad"):
        if base.endswith(suf):
            return base[: -len(suf)]
    return base


def iteration_axis(ax, dt_s: float) -> None:
    """A second x axis on top of ``ax`` counting iterations (time / dt), for linear runs."""
    sec = ax.secondary_xaxis("top", functions=(lambda t: t / dt_s, lambda k: k * dt_s))
    sec.set_xlabel("iteration [-]", fontsize=8)
    sec.tick_params(labelsize=7)


def _xaxis(ts: pd.DataFrame, by_iteration: bool) -> tuple[np.ndarray, str]:
    # always time; ``by_iteration`` adds the iteration axis on top (iteration_axis)
    return ts["time_s"].values, "time [s]"


def _onset(ax, summary: dict, by_iteration: bool) -> None:
    if summary.get("fault_onset_time_s") is not None:
        ax.axvline(summary["fault_onset_time_s"], color="0.4", ls=":", lw=1.0, label="fault onset")
    if summary.get("accommodated_time_s") is not None:
        ax.axvline(summary["accommodated_time_s"], color="tab:green", ls="--", lw=0.8,
                   label="accommodated")


def plot_outputs(ts: pd.DataFrame, summary: dict, path: Path, twin: pd.DataFrame | None = None,
                 by_iteration: bool = True, title: str | None = None) -> Path:
    """Measured outputs (the sensors in use) against time, fault-free twin dashed (Fig. 4 / 7)."""
    cols = [c for c in ts.columns if c.startswith("y_") and not c.startswith(("y_primary", "y_redundant"))]
    fig, axes = plt.subplots(len(cols), 1, figsize=(8, 1.9 * len(cols) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    x, xl = _xaxis(ts, by_iteration)
    for ax, c in zip(axes, cols):
        v, unit = to_display(c, ts[c].values)
        ax.plot(x, v, lw=1.2, label="with fault")
        if twin is not None:
            vt, _ = to_display(c, twin[c].values)
            ax.plot(x, vt, lw=1.0, ls="--", color="0.3", label="fault-free")
        ax.set_ylabel(f"{_name_of(c, 'y_')} [{unit}]")
        _onset(ax, summary, by_iteration)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel(xl)
    if by_iteration:
        iteration_axis(axes[0], summary["dt_s"])
    fig.suptitle(title or f"{summary['scenario']}: measured outputs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_residuals(ts: pd.DataFrame, summary: dict, bank: str, path: Path, by_iteration: bool = True,
                   title: str | None = None) -> Path:
    """Residual norms of one bank with their thresholds (Fig. 5 sensor bank / Fig. 8 actuator)."""
    cols = [c for c in ts.columns if c.startswith(f"res_{bank}:")]
    fig, axes = plt.subplots(len(cols), 1, figsize=(8, 1.7 * len(cols) + 0.6), sharex=True)
    axes = np.atleast_1d(axes)
    x, xl = _xaxis(ts, by_iteration)
    thr = summary.get("thresholds", {})
    for i, (ax, c) in enumerate(zip(axes, cols)):
        name = c[len("res_"):]
        ax.plot(x, ts[c].values, lw=1.1, color="tab:blue")
        if name in thr:
            ax.axhline(thr[name], color="tab:red", lw=1.0, ls="--", label=f"threshold {thr[name]:.3g}")
            # log axis: the threshold stays visible under a peak 20 x larger (paper Fig. 8)
            v = ts[c].values
            if np.any(v > 0):
                ax.set_yscale("log")
                ax.set_ylim(bottom=max(min(thr[name] / 30, float(np.percentile(v[v > 0], 5))), 1e-9))
        ax.set_ylabel(f"||r{i + 1}|| [-]")
        ax.set_title(f"r{i + 1}: {name} (insensitive to a {name.split(':')[1]} {bank} fault)",
                     fontsize=8, loc="left")
        _onset(ax, summary, by_iteration)
        ax.legend(loc="upper left", fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(xl)
    if by_iteration:
        iteration_axis(axes[0], summary["dt_s"])
    fig.suptitle(title or f"{summary['scenario']}: {bank} bank residual norms (Euclidean, log axis)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_reconfiguration(ts: pd.DataFrame, summary: dict, path: Path, twin: pd.DataFrame | None = None,
                         unaccommodated: pd.DataFrame | None = None, by_iteration: bool = True) -> Path:
    """Outputs with accommodation, without it and fault-free, and the configuration (Fig. 6 / 9).

    The lower panel shows what was reconfigured: for a sensor fault the faulty primary reading,
    the redundant one and the one in use; for an actuator fault the gains ``a_k`` of the channel.
    """
    fault = summary.get("fault") or {}
    cols = [c for c in ts.columns if c.startswith("y_") and not c.startswith(("y_primary", "y_redundant"))]
    fig, axes = plt.subplots(len(cols) + 1, 1, figsize=(8, 1.8 * (len(cols) + 1) + 0.6), sharex=True)
    x, xl = _xaxis(ts, by_iteration)
    for ax, c in zip(axes[:-1], cols):
        v, unit = to_display(c, ts[c].values)
        if unaccommodated is not None:
            vu, _ = to_display(c, unaccommodated[c].values)
            ax.plot(x, vu, lw=1.0, color="tab:orange", label="not accommodated")
        ax.plot(x, v, lw=1.2, color="tab:blue", label="accommodated")
        if twin is not None:
            vt, _ = to_display(c, twin[c].values)
            ax.plot(x, vt, lw=1.0, ls="--", color="0.3", label="fault-free")
        ax.set_ylabel(f"{_name_of(c, 'y_')} [{unit}]")
        _onset(ax, summary, by_iteration)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    ax = axes[-1]
    if fault.get("target") == "sensor":
        comp = fault["component"]
        base = [c for c in ts.columns if c.startswith(f"y_primary_{comp}_")][0]
        unit_suffix = base[len(f"y_primary_{comp}"):]
        for pre, lab, style in (("y_primary", "primary", "-"), ("y_redundant", "redundant", "--"),
                                ("y", "in use", ":")):
            v, unit = to_display(f"{pre}_{comp}{unit_suffix}", ts[f"{pre}_{comp}{unit_suffix}"].values)
            ax.plot(x, v, ls=style, lw=1.1, label=f"{comp} sensor: {lab}")
        ax.set_ylabel(f"{comp} [{unit}]")
    elif fault.get("target") == "actuator":
        comp = fault["component"]
        for c in [c for c in ts.columns if c.startswith(f"gain_{comp}_")]:
            ax.step(x, ts[c].values, where="post", lw=1.2, label=f"a of {c[len('gain_'):]}")
        ax.set_ylabel("gain a_k [-]")
        ax.set_ylim(-0.05, 1.1)
    else:
        ax.text(0.5, 0.5, "no fault: no reconfiguration", transform=ax.transAxes, ha="center")
    _onset(ax, summary, by_iteration)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    ax.set_xlabel(xl)
    if by_iteration:
        iteration_axis(axes[0], summary["dt_s"])
    fig.suptitle(f"{summary['scenario']}: reconfiguration")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_run_figures(folder: Path, ts: pd.DataFrame, summary: dict, twin: pd.DataFrame | None = None,
                      unaccommodated: pd.DataFrame | None = None) -> list[Path]:
    """All figures of a run into ``folder``; against time, linear runs also by iteration (top axis)."""
    folder = Path(folder)
    by_it = summary.get("mode") == "linear"
    out = [
        plot_outputs(ts, summary, folder / "outputs.png", twin, by_it),
        plot_residuals(ts, summary, "sensor", folder / "residuals_sensor_bank.png", by_it),
        plot_residuals(ts, summary, "actuator", folder / "residuals_actuator_bank.png", by_it),
        plot_reconfiguration(ts, summary, folder / "reconfiguration.png", twin, unaccommodated, by_it),
    ]
    return out


def write_run_folder(result, folder, figures: bool = True):
    """A run's folder: its data (:func:`ftfc.experiment.results.write_run`) and, unless
    ``figures`` is False, its figures."""
    from pathlib import Path

    from ftfc.experiment.results import write_run

    folder = write_run(result, Path(folder))
    if figures:
        write_run_figures(folder, result.timeseries, result.summary, result.twin,
                          result.unaccommodated)
    return folder
