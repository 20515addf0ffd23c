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


def _joint_panels(results: dict[str, Result], path, title: str, ylabel: str, series,
                  yscale: dict | None = None, reference=None) -> Path:
    """One panel per joint, one curve per run: ``series(result)`` gives the (N, nv) values.

    ``ylabel`` is formatted with the joint number ``j``; ``yscale`` holds the keyword
    arguments of ``Axes.set_yscale``; ``reference`` adds a dashed black curve (N, nv).
    """
    plt = _pyplot()
    first = next(iter(results.values()))
    nv = first.v.shape[1]
    figure, axes = plt.subplots(nv, 1, figsize=(8, 2.4 * nv + 0.6), sharex=True, squeeze=False)
    figure.suptitle(title)
    for j, ax in enumerate(axes[:, 0]):
        for name, result in results.items():
            ax.plot(result.t, series(result)[:, j], label=name, lw=1.0)
        if reference is not None:
            ax.plot(first.t, reference[:, j], "k--", lw=1.0, label="reference")
        ax.set_ylabel(ylabel.format(j=j + 1))
        if yscale:
            ax.set_yscale(**yscale)
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    return _save(figure, Path(path))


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
    nv = next(iter(results.values())).v.shape[1]
    reference = _angles(next(iter(results.values())).q_ref, nv)
    return _joint_panels(results, path, "Joint angles", "q{j} [rad]",
                         lambda r: _angles(r.q, nv), reference=reference)


def plot_tracking_errors(results: dict[str, Result], path) -> Path:
    """Absolute tracking errors |e| on a log scale (the paper's Fig. 2)."""
    return _joint_panels(results, path, "Absolute tracking errors", "|e{j}| [rad]",
                         lambda r: np.maximum(np.abs(r.e), 1e-12), yscale={"value": "log"})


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
    return _joint_panels(results, path, "Sliding variables", "s{j}", lambda r: r.s,
                         yscale={"value": "symlog", "linthresh": 1e-3})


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
