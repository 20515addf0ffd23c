"""Figures of closed-loop runs (matplotlib, drawn off-screen to PNG files).

The paper's Figs. 1-3 are joint angles, absolute tracking errors and torques of the three
controllers; :func:`paper_figures` draws those and a fourth, the sliding variables, for
any set of runs on the same robot (one panel per joint, labelled with the URDF's joint name;
runs saved without names number their joints from 0).

Every figure is written whole (a temporary file renamed when complete). Every curve is
drawn from the samples its pixels can show (:mod:`nftsmc_pin.viz.decimation`:
per pixel column, the first, last, smallest and largest sample), so a 10 kHz run draws in
a fraction of a second and a chattering band keeps its full height. A run whose curve
chatters (switches faster than a pixel column can show) is drawn as a shaded band, from
its minimum to its maximum in each pixel column, under the smooth curves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..exceptions import InvalidInputError
from ..files import written_whole
from ..sim.result import Result
from .decimation import column_envelope, decimate

#: Resolution of the PNG files [dots per inch].
DPI = 120

#: The unit of each library controller's sliding variable s: NFTSMC's s = e + ... is an
#: angle (eq. 8); SMC's s = ė + λe, TSMC's s = ė + α|e|^β sign(e) and ComputedTorque's
#: ė are angular rates (lengths, and their rates, for prismatic joints).
SLIDING_UNITS = {"NFTSMC": "rad", "SMC": "rad/s", "TSMC": "rad/s", "ComputedTorque": "rad/s"}

#: A curve "chatters" when its median range within one pixel column exceeds this share
#: of the range (5th to 95th percentile) of its column means; a smooth curve: a few parts
#: in a thousand, a band switching around a slowly varying mean: more than one.
CHATTER_SHARE = 0.1

#: Windows of the torque figure's moving mean and band: this many across the run.
TORQUE_WINDOWS = 400


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _columns(figure) -> int:
    """Pixel columns of the figure: an upper bound on any of its axes' widths."""
    return max(round(figure.get_figwidth() * DPI), 1)


def roughness(t, y, columns: int) -> float:
    """How much of ``y(t)``, drawn ``columns`` wide, is band rather than line.

    The median over the columns of (max − min) within a column, divided by the range of the
    column means from their 5th to their 95th percentile (which a short transient, such as
    the first instants of a run, does not stretch). 0 for a constant curve, a few
    thousandths for a smooth one, more than 1 for a band switching around a slow mean.
    A curve with a non-finite value (a diverged run's tail) counts as 0: it is drawn as a
    line, as it is.
    """
    if not np.isfinite(y).all():
        return 0.0
    _, low, high, mean = column_envelope(t, y, columns)
    if low.size < 3:
        return 0.0
    band = float(np.median(high - low))
    low_mean, high_mean = np.percentile(mean, [5, 95])
    spread = float(high_mean - low_mean)
    if band <= 0:
        return 0.0
    return band / spread if spread > 0 else np.inf


def chatters(t, y, columns: int) -> bool:
    """True when ``y(t)`` drawn ``columns`` wide is a band rather than a line.

    That is, its :func:`roughness` exceeds :data:`CHATTER_SHARE`.
    """
    return roughness(t, y, columns) > CHATTER_SHARE


def _draw(ax, t, y, columns: int, colour, label, rough: float | None = None,
          **line) -> None:
    """``y(t)`` decimated to ``columns``; a chattering curve as its shaded min-max band.

    ``rough`` is the curve's :func:`roughness` (computed when None): a band is drawn under
    every line, and rougher lines under smoother ones, so the smooth curves stay visible.
    """
    rough = roughness(t, y, columns) if rough is None else rough
    if rough > CHATTER_SHARE:
        t_mid, low, high, _ = column_envelope(t, y, columns)
        ax.fill_between(t_mid, low, high, color=colour, alpha=0.35, lw=0, label=label,
                        zorder=1)
    else:
        td, yd = decimate(t, y, columns)
        ax.plot(td, yd, color=colour, label=label, zorder=3 - rough / CHATTER_SHARE,
                **{"lw": 1.0, **line})


def _colours(plt, names) -> dict:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {name: cycle[i % len(cycle)] for i, name in enumerate(names)}


def _nv(results: dict[str, Result]) -> int:
    if not results:
        raise InvalidInputError("figures need at least one run; got an empty dict of results")
    return next(iter(results.values())).v.shape[1]


def joint_labels(result: Result) -> list[str]:
    """The panel label of each joint: its URDF name, or "joint 0", "joint 1", ...

    The names are :attr:`~nftsmc_pin.sim.result.Result.dof_names`; a run saved without
    them is numbered from 0, as its velocity coordinates are.
    """
    if result.has_joint_names:
        return result.dof_names
    return [f"joint {i}" for i in range(result.v.shape[1])]


def _panel_size(nv: int, columns: int = 1) -> tuple[float, float]:
    """(width, height) [inch] of a figure of ``nv`` rows and ``columns`` columns of panels."""
    width = 8.0 if columns == 1 else 3.4 * columns + 4.6
    return width, 1.9 * nv + 1.3


def _legend(figure, axes) -> None:
    """One legend for the figure, under the panels, in one row: never on the data."""
    handles = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="outside lower center",
                      ncols=min(len(handles), 5), fontsize=9, frameon=False)


def _joint_panels(results: dict[str, Result], path, title: str, ylabel: str, series,
                  yscale: dict | None = None, reference=None, labels=None) -> Path:
    """One panel per joint, one curve per run: ``series(result)`` gives the (N, nv) values.

    ``ylabel`` (the quantity and its unit) goes under each panel's joint name
    (:func:`joint_labels` of the first run); ``yscale`` holds the keyword
    arguments of ``Axes.set_yscale``; ``reference`` adds a dashed black curve (N, nv);
    ``labels`` maps a run's name to its legend entry. Chattering curves are drawn first, as
    bands, so that the smooth ones stay visible on top of them.
    """
    plt = _pyplot()
    nv = _nv(results)
    first = next(iter(results.values()))
    figure, axes = plt.subplots(nv, 1, figsize=_panel_size(nv), sharex=True, squeeze=False,
                                layout="constrained")
    figure.suptitle(title)
    columns = _columns(figure)
    colours = _colours(plt, results)
    joints = joint_labels(first)
    for j, ax in enumerate(axes[:, 0]):
        for name, result in results.items():
            _draw(ax, result.t, series(result)[:, j], columns, colours[name],
                  (labels or {}).get(name, name))
        if reference is not None:
            _draw(ax, first.t, reference[:, j], columns, "k", "reference", 0.0, ls="--")
        ax.set_ylabel(f"{joints[j]}\n{ylabel}")
        if yscale:
            ax.set_yscale(**yscale)
        ax.grid(alpha=0.3, which="major")
        ax.margins(x=0)
    axes[-1, 0].set_xlabel("t [s]")
    _legend(figure, axes)
    return _save(figure, Path(path))


def _save(figure, path: Path) -> Path:
    """Write ``figure`` as ``path`` (the format its suffix names, PNG without one), whole.

    Raises:
        ResultsWriteError: the file could not be written (a full disk), ``path`` named; no
            truncated figure is left (:func:`nftsmc_pin.files.written_whole`).
    """
    try:
        with written_whole(path, binary=True) as stream:
            figure.savefig(stream, dpi=DPI, format=path.suffix[1:].lower() or "png")
    finally:
        _pyplot().close(figure)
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
    nv = _nv(results)
    reference = _angles(next(iter(results.values())).q_ref, nv)
    return _joint_panels(results, path, "Joint angles", "q [rad]",
                         lambda r: _angles(r.q, nv), reference=reference)


def plot_tracking_errors(results: dict[str, Result], path) -> Path:
    """Absolute tracking errors |e| on a log scale (the paper's Fig. 2)."""
    return _joint_panels(results, path, "Absolute tracking errors", "|e| [rad]",
                         lambda r: np.maximum(np.abs(r.e), 1e-12), yscale={"value": "log"})


def plot_torques(results: dict[str, Result], path) -> Path:
    """Applied torques (the paper's Fig. 3), one panel per joint.

    Where no run chatters, the torques are drawn as they are. Where one does (a torque
    switching sign every period fills its panel as a solid block, tens of times taller than
    the others' torques), each joint gets two panels side by side. On the left, every run's
    mean torque over consecutive windows of 1/:data:`TORQUE_WINDOWS` of the run (a moving
    mean), on one scale, so that the torques the runs deliver on average compare. On the
    right, the chattering band, shaded from the minimum to the maximum of τ in each window,
    with the smooth runs drawn on top.
    """
    plt = _pyplot()
    nv = _nv(results)
    names = list(results)
    colours = _colours(plt, names)
    rough = {name: [roughness(r.t, r.tau[:, j], TORQUE_WINDOWS) for j in range(nv)]
             for name, r in results.items()}  # once per curve: it decides and draws the band
    banded = {name: [value > CHATTER_SHARE for value in values]
              for name, values in rough.items()}
    if not any(any(flags) for flags in banded.values()):
        return _joint_panels(results, path, "Control torques", "τ [N m]", lambda r: r.tau)
    figure, axes = plt.subplots(nv, 2, figsize=_panel_size(nv, 2), sharex=True, squeeze=False,
                                layout="constrained")
    first = next(iter(results.values()))
    window = (first.t[-1] - first.t[0]) / TORQUE_WINDOWS
    chattering = ", ".join(n for n in names if any(banded[n]))
    joints = joint_labels(first)
    figure.suptitle(f"Control torques ({chattering} chatters: its band is shaded)")
    for j in range(nv):
        mean_ax, band_ax = axes[j]
        for name, result in results.items():
            tau = result.tau[:, j]
            if np.isfinite(tau).all():
                t_mid, _, _, mean = column_envelope(result.t, tau, TORQUE_WINDOWS)
                mean_ax.plot(t_mid, mean, color=colours[name], lw=1.0, label=name)
            else:  # a diverged run's tail: drawn as it is
                _draw(mean_ax, result.t, tau, TORQUE_WINDOWS, colours[name], name, 0.0)
            _draw(band_ax, result.t, tau, TORQUE_WINDOWS, colours[name], name, rough[name][j])
        for ax in (mean_ax, band_ax):
            ax.grid(alpha=0.3)
            ax.margins(x=0)
        mean_ax.set_ylabel(f"{joints[j]}\nτ [N m]")
    axes[0, 0].set_title(f"mean of τ over each {1e3 * window:.3g} ms window", fontsize=10)
    axes[0, 1].set_title(f"shaded band: min to max of τ in each {1e3 * window:.3g} ms window",
                         fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _legend(figure, axes)
    return _save(figure, Path(path))


def plot_sliding_variables(results: dict[str, Result], path) -> Path:
    """Each controller's sliding variable s (its own surface, so scales and units differ)."""
    labels, units = {}, set()
    for name, result in results.items():
        unit = SLIDING_UNITS.get(str(result.settings.get("controller", name)))
        units.add(unit)
        labels[name] = name if unit is None else f"{name}: s [{unit}]"
    single = units.pop() if len(units) == 1 else None
    ylabel = "s" + (f" [{single}]" if single else " (units: legend)" if None not in units
                       else "")
    if single:
        labels = {}
    return _joint_panels(results, path, "Sliding variables (symmetric log scale)", ylabel,
                         lambda r: r.s, yscale={"value": "symlog", "linthresh": 1e-3},
                         labels=labels)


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
    figure, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for ax, (column, label) in zip(axes, (("iae", "IAE, Σ joints [rad s]"),
                                          ("effort", "effort ∫τ² dt, Σ joints [N² m² s]")),
                                   strict=True):
        totals = table.totals(column)
        names = [n for n in totals if totals[n]]
        ax.boxplot([totals[n] for n in names], showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), [f"{n}\n(n={len(totals[n])})" for n in names])
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="major")
    figure.suptitle(f"Monte Carlo: {len({r['sample'] for r in table.rows})} samples (boxes: "
                    "quartiles and median; whiskers: 1.5 × the interquartile range; circles: "
                    "runs beyond)", fontsize=10)
    return _save(figure, Path(path))


def plot_tuning_history(history, baseline_cost: float, path, *,
                        title: str = "Gain tuning: best cost per generation") -> Path:
    """The best cost per generation of a tuning run, against the starting gains' cost."""
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    plt = _pyplot()
    figure, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    ax.plot(range(1, len(history) + 1), history, "o-", label="best so far")
    ax.axhline(baseline_cost, color="k", ls="--", label="starting gains")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost (weighted IAE, effort, chattering)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_yscale("log")
    plain = FuncFormatter(lambda value, _: f"{value:.3g}")  # 0.5, 2, 1e+04: no 10^x
    ax.yaxis.set_major_formatter(plain)
    values = [v for v in (*history, baseline_cost) if v > 0]
    if values and max(values) / min(values) < 30:  # one decade or two: label 2 and 5 too
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.yaxis.set_minor_formatter(plain)
    else:
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    ax.set_title(title)
    return _save(figure, Path(path))
