"""Figures of closed-loop runs: matplotlib ``Figure`` objects, saved when given a path.

Every plot function returns its :class:`matplotlib.figure.Figure` (built without pyplot: it
shows inline in a notebook as the value of a cell, and can be restyled before it is saved)
and, when given a ``path``, also writes it there, in the format of its suffix (``.png``,
``.svg``, ``.pdf``; PNG without one), whole (a temporary file renamed when complete).

The paper's Figs. 1-3 are joint angles, absolute tracking errors and torques of the three
controllers; :func:`paper_figures` draws those and a fourth, the sliding variables, for
any set of runs on the same robot (one panel per joint, labelled with the URDF's joint name;
runs saved without names number their joints from 0). :func:`phase` draws one joint's
phase portrait, the error e against its rate ė with the law's sliding surface s = 0;
:func:`comparison` overlays any number of runs in one figure (errors, torques, phase).

Each law has one colour and one line style in every figure (:func:`law_style`, from
:data:`LAW_STYLES`; a law of your own gets a fixed one from its name). Each axis holds one
quantity in one unit: sliding variables of laws whose s has different units (NFTSMC's s is
an angle, SMC's and TSMC's an angular rate) go to panels side by side.

Every curve is drawn from the samples its pixels can show (:mod:`nftsmc_pin.viz.decimation`:
per pixel column, the first, last, smallest and largest sample), so a 10 kHz run draws in
a fraction of a second and a chattering band keeps its full height. A run whose curve
chatters (switches faster than a pixel column can show) is drawn as a shaded band, from
its minimum to its maximum in each pixel column, under the smooth curves.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np

from ..controllers.registry import LAWS, display_name, registered_name
from ..exceptions import InvalidInputError
from ..files import written_whole
from ..sim.result import Result
from .decimation import column_envelope, decimate

#: Resolution of the PNG files [dots per inch].
DPI = 120

#: The colour and line style of each library law, in every figure (by its name, the
#: ``controller`` of a run's settings). Matplotlib's first four "tab10" colours.
LAW_STYLES = {
    "NFTSMC": {"color": "#1f77b4", "ls": "-"},
    "TSMC": {"color": "#ff7f0e", "ls": "--"},
    "SMC": {"color": "#2ca02c", "ls": "-."},
    "ComputedTorque": {"color": "#9467bd", "ls": ":"},
}

#: The colours and line styles a law of your own gets one of, fixed by its name.
OTHER_COLOURS = ("#d62728", "#8c564b", "#e377c2", "#bcbd22", "#17becf")
LINE_STYLES = ("-", "--", "-.", ":")

#: The dashes of a second, third, ... run of one law (other gains): none of them is a
#: library law's (:data:`LINE_STYLES`), so a second SMC run never looks like TSMC's style.
RUN_DASHES = ((0, (1, 1)), (0, (6, 1.5)), (0, (3, 1, 1, 1, 1, 1)), (0, (8, 2, 1, 2)),
              (0, (2, 3)), (0, (10, 3)))

#: The reference's curve, and anything that is no law's (a bound, a median): black/grey.
REFERENCE_STYLE = {"color": "k", "ls": (0, (5, 3)), "lw": 0.9}
NEUTRAL_COLOUR = "k"

#: Laws whose phase-portrait line is not their recorded s = 0: (label, ė*(gains, e)).
#: ComputedTorque records s = ė (its ė = 0 line is the e axis); its line is where its PD
#: correction k_p e + k_d ė vanishes, ė* = −(k_p/k_d) e (its ``surface_rate``).
PHASE_LINES = {"ComputedTorque": ("kp e + kd ė = 0", lambda gains, e: -np.divide(
    gains["kp"], gains["kd"], out=np.zeros(1), where=np.asarray(gains["kd"]) > 0)[0] * e)}

#: A curve "chatters" when its median range within one pixel column exceeds this share
#: of the range (5th to 95th percentile) of its column means; a smooth curve: a few parts
#: in a thousand, a band switching around a slowly varying mean: more than one.
CHATTER_SHARE = 0.1

#: Windows of the torque figure's moving mean and band: this many across the run (fewer in
#: a short run, so that each window holds at least :data:`WINDOW_SAMPLES` samples).
TORQUE_WINDOWS = 400
WINDOW_SAMPLES = 20

#: The most points of a phase portrait's trajectory (evenly spaced in time).
PHASE_POINTS = 20_000


def _figure(rows: int, cols: int, size: tuple[float, float], **share):
    """A new Figure (not pyplot's: nothing to close) and its (rows, cols) axes."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, layout="constrained")
    return figure, figure.subplots(rows, cols, squeeze=False, **share)


def _columns(figure) -> int:
    """Pixel columns of the figure: an upper bound on any of its axes' widths."""
    return max(round(figure.get_figwidth() * DPI), 1)


def law_name(name: str, result: Result | None = None) -> str:
    """The law of a run: its settings' ``controller``, else ``name``, as figures name it.

    ``"nftsmc"`` or ``"Nftsmc"`` gives ``"NFTSMC"`` (its class's name, see
    :func:`~nftsmc_pin.controllers.registry.display_name`), so that a run keyed either way
    takes its law's style.
    """
    law = (result.settings.get("controller") if result is not None else None) or name
    return display_name(str(law))


def law_style(law: str) -> dict:
    """``{"color": ..., "ls": ...}`` of a law, the same in every figure.

    The library's laws: :data:`LAW_STYLES`; any other name: one of :data:`OTHER_COLOURS`
    and of :data:`LINE_STYLES`, chosen by a checksum of the name (CRC-32: the same in
    every process and session).
    """
    law = law_name(law)
    if law in LAW_STYLES:
        return dict(LAW_STYLES[law])
    code = zlib.crc32(law.encode())
    return {"color": OTHER_COLOURS[code % len(OTHER_COLOURS)],
            "ls": LINE_STYLES[(code // len(OTHER_COLOURS)) % len(LINE_STYLES)]}


def run_styles(results: dict[str, Result]) -> dict[str, dict]:
    """The style of each run of a figure: its law's (:func:`law_style`).

    A second run of a law (other gains) keeps the colour and takes the first of
    :data:`RUN_DASHES` not yet used with it (no library law's line style).
    """
    styles, used = {}, set()
    for name, result in results.items():
        style = law_style(law_name(name, result))
        if (style["color"], style["ls"]) in used:
            style["ls"] = next((ls for ls in RUN_DASHES if (style["color"], ls) not in used),
                               (0, (1, 1 + len(used))))
        used.add((style["color"], style["ls"]))
        styles[name] = style
    return styles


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


def _draw(ax, t, y, columns: int, style: dict, label, rough: float | None = None) -> None:
    """``y(t)`` decimated to ``columns``; a chattering curve as its shaded min-max band.

    ``style`` holds the line's ``color`` and ``ls`` (and ``lw``). ``rough`` is the curve's
    :func:`roughness` (computed when None): a band is drawn under every line, and rougher
    lines under smoother ones, so the smooth curves stay visible.
    """
    rough = roughness(t, y, columns) if rough is None else rough
    if rough > CHATTER_SHARE:
        t_mid, low, high, _ = column_envelope(t, y, columns)
        ax.fill_between(t_mid, low, high, color=style["color"], alpha=0.35, lw=0, label=label,
                        zorder=1)
    else:
        td, yd = decimate(t, y, columns)
        ax.plot(td, yd, label=label, zorder=3 - rough / CHATTER_SHARE, **{"lw": 1.0, **style})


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


def for_joint(label: str, unit: str) -> str:
    """An axis label in a joint's units: rad, rad/s, N m as given, or m, m/s, N (``unit`` m).

    ``unit`` is the joint's :attr:`~nftsmc_pin.sim.result.Result.dof_units` entry.
    """
    if unit != "m":
        return label
    return label.replace("N m", "N").replace("rad", "m")


def _panel_size(nv: int, columns: int = 1) -> tuple[float, float]:
    """(width, height) [inch] of a figure of ``nv`` rows and ``columns`` columns of panels."""
    width = 8.0 if columns == 1 else 3.4 * columns + 4.6
    return width, 1.9 * nv + 1.3


def _legend(figure, axes) -> None:
    """One legend for the figure, under the panels, in one row: never on the data."""
    handles = {}
    for ax in np.ravel(axes):
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if not label.startswith("_"):
                handles.setdefault(label, handle)
    if handles:
        figure.legend(list(handles.values()), list(handles), loc="outside lower center",
                      ncols=min(len(handles), 5), fontsize=9, frameon=False)


def _joint_panels(groups: list[tuple[dict[str, Result], str, str | None]], title: str,
                  series, yscale: dict | None = None, reference=None):
    """One row of panels per joint, one column per group, one curve per run.

    ``groups`` holds (runs, ylabel, column title): ``series(result)`` gives a run's
    (N, nv) values; ``ylabel`` (the quantity and its unit, one unit per column) goes
    under each panel's joint name (:func:`joint_labels` of the first run); ``yscale`` holds
    the keyword arguments of ``Axes.set_yscale``; ``reference`` adds the reference's
    curve (N, nv). Chattering curves are drawn first, as bands, so that the smooth ones
    stay visible on top of them.
    """
    everything = {name: r for runs, _, _ in groups for name, r in runs.items()}
    nv, first = _nv(everything), next(iter(everything.values()))
    figure, axes = _figure(nv, len(groups), _panel_size(nv, len(groups)), sharex=True)
    figure.suptitle(title)
    columns = _columns(figure) // len(groups)
    styles, joints, units = run_styles(everything), joint_labels(first), first.dof_units
    for c, (runs, ylabel, heading) in enumerate(groups):
        for j, ax in enumerate(axes[:, c]):
            for name, result in runs.items():
                _draw(ax, result.t, series(result)[:, j], columns, styles[name], name)
            if reference is not None:
                _draw(ax, first.t, reference[:, j], columns, REFERENCE_STYLE, "reference", 0.0)
            ax.set_ylabel(f"{joints[j]}\n{for_joint(ylabel, units[j])}")
            if yscale:
                ax.set_yscale(**yscale)
            ax.grid(alpha=0.3, which="major")
            ax.margins(x=0)
        if heading:
            axes[0, c].set_title(heading, fontsize=10)
        axes[-1, c].set_xlabel("t [s]")
    _legend(figure, axes)
    return figure


def _save(figure, path: Path) -> Path:
    """Write ``figure`` as ``path`` (the format its suffix names, PNG without one), whole.

    Raises:
        ResultsWriteError: the file could not be written (a full disk), ``path`` named; no
            truncated figure is left (:func:`nftsmc_pin.files.written_whole`).
    """
    with written_whole(path, binary=True) as stream:
        figure.savefig(stream, dpi=DPI, format=path.suffix[1:].lower() or "png")
    return path


def _done(figure, path):
    """``figure``, written to ``path`` first when a path is given."""
    if path is not None:
        _save(figure, Path(path))
    return figure


def _angles(q: np.ndarray, nv: int) -> np.ndarray:
    """One coordinate per joint: q itself, or the angle of each (cos, sin) pair."""
    if q.shape[1] == nv:
        return q
    if q.shape[1] == 2 * nv:  # every joint continuous
        return np.unwrap(np.arctan2(q[:, 1::2], q[:, 0::2]), axis=0)
    raise InvalidInputError("joint angles can be drawn for nq = nv or all-continuous models only")


def plot_joint_angles(results: dict[str, Result], path=None):
    """Joint angles q [rad] of each run and the reference (the paper's Fig. 1): a Figure."""
    nv = _nv(results)
    reference = _angles(next(iter(results.values())).q_ref, nv)
    figure = _joint_panels([(results, "q [rad]", None)], "Joint angles",
                           lambda r: _angles(r.q, nv), reference=reference)
    return _done(figure, path)


def plot_tracking_errors(results: dict[str, Result], path=None):
    """Absolute tracking errors |e| [rad] on a log scale (the paper's Fig. 2): a Figure."""
    figure = _joint_panels([(results, "|e| [rad]", None)], "Absolute tracking errors",
                           lambda r: np.maximum(np.abs(r.e), 1e-12), yscale={"value": "log"})
    return _done(figure, path)


def _windows(results: dict[str, Result]) -> int:
    """The torque windows: :data:`TORQUE_WINDOWS`, or fewer for a run of few samples."""
    shortest = min(r.t.size for r in results.values())
    return max(10, min(TORQUE_WINDOWS, shortest // WINDOW_SAMPLES))


def plot_torques(results: dict[str, Result], path=None):
    """Applied torques τ [N m] (the paper's Fig. 3), one panel per joint: a Figure.

    Where no run chatters, the torques are drawn as they are. Where one does (a torque
    switching sign every period fills its panel as a solid block, tens of times taller than
    the others' torques), each joint gets two panels side by side. On the left, every run's
    mean torque over consecutive windows of 1/:data:`TORQUE_WINDOWS` of the run (fewer, of
    :data:`WINDOW_SAMPLES` samples at least, in a short run; a moving
    mean), on one scale, so that the torques the runs deliver on average compare. On the
    right, the chattering band, shaded from the minimum to the maximum of τ in each window,
    with the smooth runs drawn on top.
    """
    nv, names, windows = _nv(results), list(results), _windows(results)
    rough = {name: [roughness(r.t, r.tau[:, j], windows) for j in range(nv)]
             for name, r in results.items()}  # once per curve: it decides and draws the band
    banded = [n for n in names if any(value > CHATTER_SHARE for value in rough[n])]
    if not banded:
        return _done(_joint_panels([(results, "τ [N m]", None)], "Control torques",
                                   lambda r: r.tau), path)
    figure, axes = _figure(nv, 2, _panel_size(nv, 2), sharex=True)
    first = next(iter(results.values()))
    window = (first.t[-1] - first.t[0]) / windows
    styles, joints = run_styles(results), joint_labels(first)
    figure.suptitle(f"Control torques ({', '.join(banded)} chatters: its band is shaded)")
    for j in range(nv):
        mean_ax, band_ax = axes[j]
        for name, result in results.items():
            tau = result.tau[:, j]
            if np.isfinite(tau).all():
                t_mid, _, _, mean = column_envelope(result.t, tau, windows)
                mean_ax.plot(t_mid, mean, label=name, **{"lw": 1.0, **styles[name]})
            else:  # a diverged run's tail: drawn as it is
                _draw(mean_ax, result.t, tau, windows, styles[name], name, 0.0)
            _draw(band_ax, result.t, tau, windows, styles[name], name, rough[name][j])
        for ax in (mean_ax, band_ax):
            ax.grid(alpha=0.3)
            ax.margins(x=0)
            ax.set_ylabel(f"{joints[j]}\n{for_joint('τ [N m]', first.dof_units[j])}")
    axes[0, 0].set_title(f"mean of τ over each {1e3 * window:.3g} ms window", fontsize=10)
    axes[0, 1].set_title(f"shaded band: min to max of τ in each {1e3 * window:.3g} ms window",
                         fontsize=10)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    _legend(figure, axes)
    return _done(figure, path)


def _law_class(name: str, result: Result):
    """The registered class of a run's law, or None (a law of your own, unregistered)."""
    key = registered_name(law_name(name, result))
    return None if key is None else LAWS[key]


def sliding_unit(name: str, result: Result) -> str | None:
    """The unit of a run's sliding variable s: its law's ``sliding_unit``, else None."""
    cls = _law_class(name, result)
    return getattr(cls, "sliding_unit", None) or None


def plot_sliding_variables(results: dict[str, Result], path=None):
    """Each controller's sliding variable s, on its own surface: a Figure.

    Laws whose s has one unit share panels; runs of laws with another unit (NFTSMC's s is an
    angle [rad], SMC's and TSMC's a rate [rad/s]) go to a column of their own, so that each
    axis holds one unit. A law of unknown unit is labelled plain "s".
    """
    groups: dict[str | None, dict[str, Result]] = {}
    for name, result in results.items():
        groups.setdefault(sliding_unit(name, result), {})[name] = result
    columns = [(runs, "s" if unit is None else f"s [{unit}]",
                None if len(groups) == 1 else f"s in {unit or 'its own unit'}: "
                + ", ".join(runs)) for unit, runs in groups.items()]
    figure = _joint_panels(columns, "Sliding variables (symmetric log scale)", lambda r: r.s,
                           yscale={"value": "symlog", "linthresh": 1e-3})
    return _done(figure, path)


def _gain_of_joint(value, joint: int):
    """One joint's value of a gain as a run's settings store it (a number or a list)."""
    if isinstance(value, list | tuple | np.ndarray):
        return float(np.asarray(value, dtype=float)[joint])
    return value


def surface_rate(name: str, result: Result, joint: int, e, controller=None):
    """ė*(e) [rad/s] of a run's law at joint ``joint``: the error rate with s(e, ė*) = 0.

    s is the variable the run recorded (``result.s``), the law's ``sliding_surface``
    f(e) + g(ė) with the run's gains (``settings["gains"]``; with ``controller``, the law
    the run used, its class and gains); ė* solves f(e) + g(ė*) = 0 by bisection (g
    increases with ė for every library law), to 2⁻⁶⁰ of its bracket: for NFTSMC, SMC and
    TSMC, their ``surface_rate`` to rounding. A law of :data:`PHASE_LINES` gives its own
    line instead (ComputedTorque, which has no sliding surface and records s = ė: its
    ``surface_rate``, ė* = −(k_p/k_d) e, where its PD correction vanishes). A law without
    ``sliding_surface`` but with a ``surface_rate`` (a law of your own, given as
    ``controller``) gives the latter; None (no line drawn) for a law that gives neither (a
    law of your own, unregistered and not given as ``controller``), or a run that does not
    store its gains.
    """
    e = np.asarray(e, dtype=float)
    cls = type(controller) if controller is not None else _law_class(name, result)
    if cls is not None and getattr(cls, "name", None) in PHASE_LINES:
        stored = getattr(controller, "gains", None) or result.settings.get("gains", {})
        try:
            gains = {k: np.atleast_1d(_gain_of_joint(v, joint)) for k, v in stored.items()}
            return PHASE_LINES[cls.name][1](gains, e)
        except (KeyError, TypeError, ValueError):
            return None
    if cls is None or not hasattr(cls, "sliding_surface"):
        if controller is None or not hasattr(controller, "surface_rate"):
            return None
        rows = np.zeros((e.size, result.v.shape[1]))
        rows[:, joint] = e
        return np.asarray(controller.surface_rate(rows))[:, joint]
    stored = getattr(controller, "gains", None) or result.settings.get("gains", {})
    gains = {k: _gain_of_joint(v, joint) for k, v in stored.items()}

    def s(ed):
        f, g = cls.sliding_surface(gains, e, ed)
        return f + g

    try:
        s(e)
    except (KeyError, TypeError, ValueError):  # a run without its gains (an old file)
        return None
    low, high = -np.ones_like(e), np.ones_like(e)
    for _ in range(1100):  # widen the bracket until s(low) <= 0 <= s(high)
        wide_low, wide_high = s(low) > 0, s(high) < 0
        if not (wide_low.any() or wide_high.any()):
            break
        low[wide_low] *= 2.0
        high[wide_high] *= 2.0
    for _ in range(60):
        middle = 0.5 * (low + high)
        above = s(middle) > 0
        high, low = np.where(above, middle, high), np.where(above, low, middle)
    return 0.5 * (low + high)


def _joint_index(result: Result, joint) -> int:
    """A joint given by its index or its URDF name, as an index of v's columns."""
    names = result.dof_names
    if isinstance(joint, str):
        if joint not in names:
            raise InvalidInputError(f"joint {joint!r} is not a joint of the run; its joints: "
                                    f"{', '.join(names)}")
        return names.index(joint)
    if isinstance(joint, bool) or not isinstance(joint, int | np.integer) or not (
            0 <= joint < len(names)):
        raise InvalidInputError(f"joint must be a joint name or an index in 0..{len(names) - 1}"
                                f"; got {joint!r}")
    return int(joint)


def _phase_panel(ax, results: dict[str, Result], joint: int, styles: dict,
                 controllers: dict) -> None:
    """Runs' (e, ė) of ``joint`` [rad, rad/s], each law's s = 0 (ė = ė*(e)), the starts."""
    from matplotlib.ticker import MaxNLocator

    lows, highs = [], []
    for name, result in results.items():
        stride = max(1, result.t.size // PHASE_POINTS)
        e = result.e[::stride, joint]
        ed = (result.v - result.v_ref)[::stride, joint]
        ax.plot(e, ed, label=name, **{"lw": 0.9, **styles[name]})
        ax.plot(e[:1], ed[:1], "o", color=styles[name]["color"], ms=4, label="_start")
        finite = np.isfinite(e) & np.isfinite(ed)
        lows.append((e[finite].min(initial=0.0), ed[finite].min(initial=0.0)))
        highs.append((e[finite].max(initial=0.0), ed[finite].max(initial=0.0)))
    (e_low, ed_low), (e_high, ed_high) = np.min(lows, axis=0), np.max(highs, axis=0)
    pad_e, pad_ed = 0.05 * (e_high - e_low) or 1e-3, 0.05 * (ed_high - ed_low) or 1e-3
    grid = np.linspace(e_low - pad_e, e_high + pad_e, 401)
    for name, result in results.items():
        rate = surface_rate(name, result, joint, grid, controllers.get(name))
        if rate is not None:
            line = PHASE_LINES.get(law_name(name, result), ("s = 0",))[0]
            ax.plot(grid, rate, color=styles[name]["color"], lw=3.0, alpha=0.3,
                    label=f"{name}: {line}", zorder=1)
    ax.axhline(0.0, color="0.6", lw=0.5, zorder=0)
    ax.axvline(0.0, color="0.6", lw=0.5, zorder=0)
    ax.set_xlim(grid[0], grid[-1])
    ax.set_ylim(ed_low - pad_ed, ed_high + pad_ed)
    ax.xaxis.set_major_locator(MaxNLocator(nbins=5))  # three panels abreast: labels apart
    ax.grid(alpha=0.3)


def phase(result: Result, joint=0, path=None, *, controller=None, name: str | None = None):
    """One joint's phase portrait: the error e [rad] against its rate ė [rad/s]: a Figure.

    The trajectory starts at the dot; the wide pale line is the law's sliding surface
    s(e, ė) = 0, ė = ė*(e) (:func:`surface_rate`, from the run's law and gains, or those of
    ``controller``). A sliding-mode law reaches that line and slides along it to the
    origin. ``joint`` is an index or the URDF's joint name; ``name`` labels the run (its
    law's name by default).

    Raises:
        InvalidInputError: no such joint.
    """
    name = name or law_name("run", result)
    j = _joint_index(result, joint)
    figure, axes = _figure(1, 1, (6.4, 4.8))
    _phase_panel(axes[0, 0], {name: result}, j, run_styles({name: result}),
                 {name: controller})
    unit = result.dof_units[j]
    axes[0, 0].set_xlabel(f"{joint_labels(result)[j]}: e [{unit}]")
    axes[0, 0].set_ylabel(f"ė [{unit}/s]")
    figure.suptitle(f"Phase portrait of {joint_labels(result)[j]} ({name})")
    _legend(figure, axes)
    return _done(figure, path)


def plot_phase_portraits(results: dict[str, Result], path=None, *,
                         controllers: dict | None = None):
    """Every joint's phase portrait, e [rad] against ė [rad/s], every run overlaid: a Figure.

    One panel per joint (three to a row), each law's trajectory and its surface s = 0 in its
    colour (see :func:`phase`); ``controllers`` maps a run's name to the law it ran (a law
    of your own, unregistered, draws its surface from it).
    """
    nv = _nv(results)
    first = next(iter(results.values()))
    cols = min(nv, 3)
    rows = -(-nv // cols)
    figure, axes = _figure(rows, cols, (3.6 * cols + 1.0, 3.0 * rows + 1.2))
    styles, joints = run_styles(results), joint_labels(first)
    for j, ax in enumerate(axes.flat):
        if j >= nv:
            ax.set_visible(False)
            continue
        _phase_panel(ax, results, j, styles, controllers or {})
        ax.set_title(joints[j], fontsize=10)
        ax.set_xlabel(f"e [{first.dof_units[j]}]")
        ax.set_ylabel(f"ė [{first.dof_units[j]}/s]")
    figure.suptitle("Phase portraits (dot: start; wide pale line: the law's s = 0)")
    _legend(figure, axes)
    return _done(figure, path)


def comparison(results: dict[str, Result], path=None, *, controllers: dict | None = None):
    """Any number of runs overlaid in one figure: a Figure, one row per joint.

    The error and torque columns share one time axis (labelled t [s] under the last row);
    each phase panel has its own e axis. A prismatic joint's row is in m, m/s and N.

    Columns: the absolute tracking error |e| [rad] (log scale), the torque τ [N m] (its
    mean over 1/:data:`TORQUE_WINDOWS` windows where a run chatters, as in
    :func:`plot_torques`), and the phase portrait e [rad] against ė [rad/s] with each law's
    surface s = 0 (:func:`phase`).
    """
    nv = _nv(results)
    first = next(iter(results.values()))
    figure, axes = _figure(nv, 3, (13.0, 2.4 * nv + 1.3))
    for ax in axes[:, :2].flat:  # one time axis for the error and torque columns
        if ax is not axes[0, 0]:
            ax.sharex(axes[0, 0])
    styles, joints, columns = run_styles(results), joint_labels(first), _columns(figure) // 3
    units = first.dof_units
    for j in range(nv):
        error_ax, torque_ax, phase_ax = axes[j]
        for name, r in results.items():
            _draw(error_ax, r.t, np.maximum(np.abs(r.e[:, j]), 1e-12), columns, styles[name],
                  name)
            tau = r.tau[:, j]
            if chatters(r.t, tau, columns) and np.isfinite(tau).all():
                t_mid, _, _, tau = column_envelope(r.t, tau, _windows(results))
                torque_ax.plot(t_mid, tau, label=name, **{"lw": 1.0, **styles[name]})
            else:
                _draw(torque_ax, r.t, tau, columns, styles[name], name, 0.0)
        _phase_panel(phase_ax, results, j, styles, controllers or {})
        error_ax.set_yscale("log")
        error_ax.set_ylabel(f"{joints[j]}\n|e| [{units[j]}]")
        torque_ax.set_ylabel(for_joint("τ [N m]", units[j]))
        phase_ax.set_ylabel(f"ė [{units[j]}/s]")
        phase_ax.set_xlabel(f"e [{units[j]}]")  # each phase panel its own e axis
        for ax in (error_ax, torque_ax):
            ax.grid(alpha=0.3)
            ax.margins(x=0)
            if j < nv - 1:  # the shared time axis: labelled under the last row
                ax.tick_params(labelbottom=False)
    for ax in axes[-1, :2]:
        ax.set_xlabel("t [s]")
    for ax, title in zip(axes[0], ("tracking error", "torque (moving mean where it chatters)",
                                   "phase portrait, s = 0 pale"), strict=True):
        ax.set_title(title, fontsize=10)
    figure.suptitle(f"{', '.join(results)}: {len(results)} run(s) compared")
    _legend(figure, axes)
    return _done(figure, path)


#: The files of :func:`paper_figures` and of :func:`run_figures`, by what they show.
PAPER_FIGURES = {"fig1_joint_angles.png": plot_joint_angles,
                 "fig2_tracking_errors.png": plot_tracking_errors,
                 "fig3_torques.png": plot_torques,
                 "fig4_sliding_variables.png": plot_sliding_variables}


def run_figures(results: dict[str, Result], out_dir=None, *, phase_portraits: bool = False,
                controllers: dict | None = None) -> dict[str, object]:
    """The paper's four figures of ``results`` (and their phase portraits): Figures by file.

    ``{"fig1_joint_angles.png": Figure, ...}``, with ``"fig5_phase_portraits.png"`` when
    ``phase_portraits``; each written to ``out_dir`` (created) when given.
    """
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    figures = {file: draw(results, None if out is None else out / file)
               for file, draw in PAPER_FIGURES.items()}
    if phase_portraits:
        file = "fig5_phase_portraits.png"
        figures[file] = plot_phase_portraits(results, None if out is None else out / file,
                                             controllers=controllers)
    return figures


def paper_figures(results: dict[str, Result], out_dir) -> list[Path]:
    """Figs. 1-3 of the paper for ``results`` and the sliding variables, as PNG files.

    The files written, in ``out_dir`` (created); :func:`run_figures` gives the Figures.
    """
    return [Path(out_dir) / file for file in run_figures(results, out_dir)]


def plot_study_distributions(table, path=None):
    """Box plots of each controller's IAE and control effort (Σ joints) in a study: a Figure.

    Each law's box in its colour (:func:`law_style`), its median line black.
    """
    figure, axes = _figure(1, 2, (10, 4))
    for ax, (column, label) in zip(axes[0], (("iae", "IAE, Σ joints [rad s]"),
                                             ("effort", "effort ∫τ² dt, Σ joints [N² m² s]")),
                                   strict=True):
        totals = table.totals(column)
        names = [n for n in totals if totals[n]]
        boxes = ax.boxplot([totals[n] for n in names], showfliers=True, patch_artist=True,
                           medianprops={"color": NEUTRAL_COLOUR, "label": "_median"})
        for box, name in zip(boxes["boxes"], names, strict=True):
            box.set(facecolor=law_style(name)["color"], alpha=0.5)
        ax.set_xticks(range(1, len(names) + 1), [f"{n}\n(n={len(totals[n])})" for n in names])
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="major")
    figure.suptitle(f"Monte Carlo: {len({r['sample'] for r in table.rows})} samples (boxes: "
                    "quartiles and median; whiskers: 1.5 × the interquartile range; circles: "
                    "runs beyond)", fontsize=10)
    return _done(figure, path)


def plot_tuning_history(history, baseline_cost: float, path=None, *,
                        title: str = "Gain tuning: best cost per generation",
                        law: str | None = None):
    """The best cost per generation of a tuning run, against the starting gains': a Figure.

    The cost is :mod:`nftsmc_pin.study.tuning`'s J = Σ IAE + w_e Σ ∫τ² dt + w_c Σ TV(τ)/T
    in rad s (IAE's unit; the weights :class:`~nftsmc_pin.study.tuning.Cost` are in rad s
    per their term's unit). ``law`` (the tuned law) colours the curve as in every figure;
    the starting gains' line is black.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

    figure, axes = _figure(1, 1, (7, 4))
    ax = axes[0, 0]
    style = law_style(law) if law is not None else {"color": NEUTRAL_COLOUR, "ls": "-"}
    ax.plot(range(1, len(history) + 1), history, marker="o", label=f"best so far ({law})"
            if law else "best so far", **style)
    ax.axhline(baseline_cost, color=NEUTRAL_COLOUR, ls=(0, (5, 3)), label="starting gains")
    ax.set_xlabel("generation")
    ax.set_ylabel("cost J: Σ IAE + weighted effort\nand chattering [rad s]")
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
    return _done(figure, path)
