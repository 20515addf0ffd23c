"""Figures of closed-loop runs (matplotlib, drawn off-screen to PNG files).

The paper's Figs. 1-3 are joint angles, absolute tracking errors and torques of the three
controllers; :func:`paper_figures` draws those and a fourth, the sliding variables, for
any set of runs on the same robot (one panel per joint).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .exceptions import InvalidInputError
from .simulate import Result


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panels(plt, nv: int, title: str):
    figure, axes = plt.subplots(nv, 1, figsize=(8, 2.4 * nv + 0.6), sharex=True, squeeze=False)
    figure.suptitle(title)
    return figure, axes[:, 0]


def _save(figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    figure.clf()
    return path


def _angles(q: np.ndarray, nv: int) -> np.ndarray:
    """One coordinate per joint: q itself, or the angle of each (cos, sin) pair."""
    if q.shape[1] == nv:
        return q
    if q.shape[1] == 2 * nv:  # every joint continuous
        return np.unwrap(np.arctan2(q[:, 1::2], q[:, 0::2]), axis=0)
    raise InvalidInputError("joint angles can be drawn for nq = nv or all-continuous models only")


def plot_joint_angles(results: dict[str, Result], path) -> Path:
    """Joint angles of each run and the reference (the paper's Fig. 1)."""
    plt = _pyplot()
    first = next(iter(results.values()))
    nv = first.v.shape[1]
    figure, axes = _panels(plt, nv, "Joint angles")
    reference = _angles(first.q_ref, nv)
    for j, ax in enumerate(axes):
        for name, result in results.items():
            ax.plot(result.t, _angles(result.q, nv)[:, j], label=name, lw=1.2)
        ax.plot(first.t, reference[:, j], "k--", lw=1.0, label="reference")
        ax.set_ylabel(f"q{j + 1} [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return _save(figure, Path(path))


def plot_tracking_errors(results: dict[str, Result], path) -> Path:
    """Absolute tracking errors |e| on a log scale (the paper's Fig. 2)."""
    plt = _pyplot()
    first = next(iter(results.values()))
    figure, axes = _panels(plt, first.v.shape[1], "Absolute tracking errors")
    for j, ax in enumerate(axes):
        for name, result in results.items():
            ax.semilogy(result.t, np.maximum(np.abs(result.e[:, j]), 1e-12), label=name, lw=1.0)
        ax.set_ylabel(f"|e{j + 1}| [rad]")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return _save(figure, Path(path))


def plot_torques(results: dict[str, Result], path) -> Path:
    """Applied torques (the paper's Fig. 3), one column per run.

    Separate columns, each with its own scale, so that a chattering run (hundreds of N m
    switching every period) does not flatten the smooth ones.
    """
    plt = _pyplot()
    first = next(iter(results.values()))
    nv, columns = first.v.shape[1], len(results)
    figure, axes = plt.subplots(nv, columns, figsize=(3.2 * columns + 1.5, 2.4 * nv + 0.6),
                                sharex=True, squeeze=False)
    figure.suptitle("Control torques")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, (name, result) in enumerate(results.items()):
        for j in range(nv):
            ax = axes[j, c]
            ax.plot(result.t, result.tau[:, j], lw=0.8, color=colours[c % len(colours)])
            ax.grid(alpha=0.3)
            if c == 0:
                ax.set_ylabel(f"τ{j + 1} [N m]")
        axes[0, c].set_title(name)
        axes[-1, c].set_xlabel("t [s]")
    return _save(figure, Path(path))


def plot_sliding_variables(results: dict[str, Result], path) -> Path:
    """Each controller's sliding variable s (its own surface, so scales differ)."""
    plt = _pyplot()
    first = next(iter(results.values()))
    figure, axes = _panels(plt, first.v.shape[1], "Sliding variables")
    for j, ax in enumerate(axes):
        for name, result in results.items():
            ax.plot(result.t, result.s[:, j], label=name, lw=0.8)
        ax.set_ylabel(f"s{j + 1}")
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    return _save(figure, Path(path))


def paper_figures(results: dict[str, Result], out_dir) -> list[Path]:
    """Figs. 1-3 of the paper for ``results`` and the sliding variables, as PNG files."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_joint_angles(results, out / "fig1_joint_angles.png"),
        plot_tracking_errors(results, out / "fig2_tracking_errors.png"),
        plot_torques(results, out / "fig3_torques.png"),
        plot_sliding_variables(results, out / "fig4_sliding_variables.png"),
    ]


def plot_study_distributions(table, path) -> Path:
    """Box plots of each controller's IAE and control effort (summed over joints) in a study."""
    plt = _pyplot()
    figure, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (column, label) in zip(axes, (("iae", "IAE, Σ joints [rad s]"),
                                          ("effort", "effort ∫τ² dt, Σ joints [N² m² s]")),
                                   strict=True):
        totals = table.totals(column)
        names = [n for n in totals if totals[n]]
        ax.boxplot([totals[n] for n in names], showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), [f"{n}\n(n={len(totals[n])})" for n in names])
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    figure.suptitle(f"Monte Carlo: {len({r['sample'] for r in table.rows})} samples")
    return _save(figure, Path(path))


def plot_tuning_history(history, baseline_cost: float, path) -> Path:
    """The best cost per generation of a tuning run, against the starting gains' cost."""
    plt = _pyplot()
    figure, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(1, len(history) + 1), history, "o-", label="best so far")
    ax.axhline(baseline_cost, color="k", ls="--", label="starting gains")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    return _save(figure, Path(path))
