"""PNG figures of analysed runs (matplotlib, Agg canvas; no display, no pyplot state).

Per run: displacement vs reference, tracking errors, synchronisation error, valve currents,
chamber pressures (when recorded). Several runs: overlays comparing them, like the paper's
Figures 8 (tracking and error of both cylinders) and 9 (synchronisation error).
Axes in mm, mA, MPa and s for reading; the data stay SI in the RunData.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from segment_lift_ros.bagio import RunData
from segment_lift_ros.core.metrics import DEFAULT_BAND, RATED_CURRENT, MotionMetrics
from segment_lift_ros.names import SIDES

_DPI = 100


def slug(text: str) -> str:
    """A file-name-safe version of a label."""
    out = re.sub(r'[^A-Za-z0-9._-]+', '_', text).strip('_')
    return out or 'run'


def _figure(rows: int, title: str, height: float = 2.6) -> tuple[Figure, np.ndarray]:
    fig = Figure(figsize=(9.0, 0.8 + height * rows), dpi=_DPI, layout='constrained')
    FigureCanvasAgg(fig)
    axes = np.atleast_1d(fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])
    fig.suptitle(title)
    axes[-1].set_xlabel('time (s)')
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return fig, axes


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def _mark_motions(ax, motions: Sequence[MotionMetrics]) -> None:
    for mo in motions:
        if np.isfinite(mo.t_start):
            ax.axvline(mo.t_start, color='0.6', lw=0.8, ls=':')


def plot_run(run: RunData, motions: Sequence[MotionMetrics], out_dir: str | Path,
             stem: str | None = None, band: float = DEFAULT_BAND,
             rated: float = RATED_CURRENT) -> list[Path]:
    """Write the per-run PNGs into ``out_dir`` as ``<stem>_<kind>.png``; return the paths.

    Kinds: displacement, error, sync, and valve / pressure when the run recorded them."""
    out_dir = Path(out_dir)
    stem = stem or slug(run.label)
    figures = [('displacement', _displacement_figure(run, motions)),
               ('error', _error_figure(run, motions, band)),
               ('sync', _sync_figure(run, motions))]
    if run.u is not None:
        figures.append(('valve', _valve_figure(run, motions, rated)))
    if run.p_cap is not None and run.p_rod is not None:
        figures.append(('pressure', _pressure_figure(run)))
    return [_save(fig, out_dir / f'{stem}_{kind}.png') for kind, fig in figures]


def _displacement_figure(run: RunData, motions: Sequence[MotionMetrics]) -> Figure:
    fig, axes = _figure(2, f'{run.label}: displacement ({run.signal}) vs reference')
    for j, ax in enumerate(axes):
        ax.plot(run.t, run.r[:, j] * 1e3, 'k--', lw=1.0, label='reference r')
        if run.signal != 'raw' and run.y_raw is not None:
            ax.plot(run.t, run.y_raw[:, j] * 1e3, color='0.65', lw=0.6, label='raw')
        ax.plot(run.t, run.y[:, j] * 1e3, lw=1.2, label=f'y ({run.signal})')
        ax.set_ylabel(f'{SIDES[j]} (mm)')
        _mark_motions(ax, motions)
        ax.legend(loc='best', fontsize=8)
    return fig


def _error_figure(run: RunData, motions: Sequence[MotionMetrics], band: float) -> Figure:
    """Tracking error with the settling band and each motion's settling instant."""
    fig, axes = _figure(2, f'{run.label}: tracking error e = r - y')
    e = run.r - run.y
    for j, ax in enumerate(axes):
        ax.plot(run.t, e[:, j] * 1e3, lw=1.0, label=f'e {SIDES[j]}')
        for sign in (-1, 1):
            ax.axhline(sign * band * 1e3, color='tab:red', lw=0.8, ls='--')
        for mo in motions:
            if np.isfinite(mo.settling_time[j]):
                ax.axvline(mo.t_start + mo.settling_time[j], color='tab:green', lw=0.8)
        _mark_motions(ax, motions)
        ax.set_ylabel('error (mm)')
        ax.legend(loc='best', fontsize=8)
    return fig


def _sync_figure(run: RunData, motions: Sequence[MotionMetrics]) -> Figure:
    """Raw and reference-relative synchronisation error."""
    fig, axes = _figure(1, f'{run.label}: synchronisation error')
    ax = axes[0]
    ax.plot(run.t, (run.y[:, 0] - run.y[:, 1]) * 1e3, lw=1.0, label='y_L - y_R')
    rel = (run.y[:, 0] - run.y[:, 1]) - (run.r[:, 0] - run.r[:, 1])
    ax.plot(run.t, rel * 1e3, lw=0.8, ls='--', label='(y_L - y_R) - (r_L - r_R)')
    ax.set_ylabel('sync error (mm)')
    _mark_motions(ax, motions)
    ax.legend(loc='best', fontsize=8)
    return fig


def _valve_figure(run: RunData, motions: Sequence[MotionMetrics], rated: float) -> Figure:
    """Valve currents (held between commands) against the rated current."""
    fig, axes = _figure(1, f'{run.label}: valve current')
    ax = axes[0]
    for j in range(2):
        ax.step(run.t, run.u[:, j] * 1e3, where='post', lw=1.0, label=SIDES[j])
    for sign in (-1, 1):
        ax.axhline(sign * rated * 1e3, color='tab:red', lw=0.8, ls='--')
    ax.set_ylabel('current (mA)')
    _mark_motions(ax, motions)
    ax.legend(loc='best', fontsize=8)
    return fig


def _pressure_figure(run: RunData) -> Figure:
    fig, axes = _figure(2, f'{run.label}: chamber pressures')
    for j, ax in enumerate(axes):
        ax.plot(run.t, run.p_cap[:, j] * 1e-6, lw=1.0, label='cap')
        ax.plot(run.t, run.p_rod[:, j] * 1e-6, lw=1.0, label='rod')
        ax.set_ylabel(f'{SIDES[j]} (MPa)')
        ax.legend(loc='best', fontsize=8)
    return fig


def legend_labels(runs: Sequence[RunData]) -> list[str]:
    """Labels for an overlay: the method alone when every run shares one scenario."""
    scenarios = {r.scenario for r in runs}
    if len(scenarios) == 1 and None not in scenarios and all(r.method for r in runs) \
            and all(r.label == ' / '.join(p for p in (r.scenario, r.method) if p)
                    for r in runs):
        return [r.method for r in runs]
    return [r.label for r in runs]


def plot_overlay(runs: Sequence[RunData], out_dir: str | Path, stem: str = 'overlay',
                 band: float = DEFAULT_BAND) -> list[Path]:
    """Overlay figures of several runs: tracking (2x2, as the paper's Fig. 8) and sync (Fig. 9)."""
    out_dir = Path(out_dir)
    labels = legend_labels(runs)
    fig = Figure(figsize=(12.0, 7.5), dpi=_DPI, layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 2, sharex=True)
    fig.suptitle('tracking of the left and right cylinders')
    for j in range(2):
        top, bottom = axes[0, j], axes[1, j]
        top.plot(runs[0].t, runs[0].r[:, j] * 1e3, 'k--', lw=1.0, label='reference')
        for run, label in zip(runs, labels):
            top.plot(run.t, run.y[:, j] * 1e3, lw=1.0, label=label)
            bottom.plot(run.t, (run.r[:, j] - run.y[:, j]) * 1e3, lw=1.0, label=label)
        for sign in (-1, 1):
            bottom.axhline(sign * band * 1e3, color='tab:red', lw=0.8, ls='--')
        top.set_title(f'{SIDES[j]} cylinder displacement')
        bottom.set_title(f'{SIDES[j]} cylinder tracking error')
        top.set_ylabel('displacement (mm)')
        bottom.set_ylabel('error (mm)')
        bottom.set_xlabel('time (s)')
        for ax in (top, bottom):
            ax.grid(True, alpha=0.3)
            ax.legend(loc='best', fontsize=8)
    paths = [_save(fig, out_dir / f'{stem}_tracking.png')]

    fig, axes = _figure(1, 'synchronisation error y_L - y_R')
    ax = axes[0]
    for run, label in zip(runs, labels):
        ax.plot(run.t, (run.y[:, 0] - run.y[:, 1]) * 1e3, lw=1.0, label=label)
    ax.set_ylabel('sync error (mm)')
    ax.legend(loc='best', fontsize=8)
    paths.append(_save(fig, out_dir / f'{stem}_sync.png'))
    return paths
