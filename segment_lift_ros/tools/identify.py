"""``segment-lift identify INPUT``: offline pre-processing and identification (paper §3, §5.3).

INPUT is a rosbag2 bag directory (topics ``<ns>/filtered/displacement``: JointState
position; ``<ns>/valve_command``: JointState effort = valve current in A, header stamp = the
measurement it answers, applied from that stamp to the next step) or a CSV file with the
columns ``t, u_left, y_left, u_right, y_right`` (s, A, m; ``u`` of a row applied from that
row's t to the next). Both become one uniform grid of period ``--dt``: y(k) the last
displacement at or before t_k, u(k) the time-average of the held command over
[t_k, t_k + dt) (the exact zero-order-hold input of the interval).

Steps: optional pre-processing of the displacement (``--preprocess``: ``paper`` = the
paper's TVF-EMD/Kalman/SG/MVMD/Butterworth pipeline of ``core.preprocessing``, ``lowpass``
= median + zero-phase Butterworth, ``causal`` = causal median + Butterworth, ``none``);
the estimators of ``core.identification`` on the first ``1 - holdout`` of the record; on the
held-back rest, the RMSE of the one-step prediction and of the free-run simulation against
the measured displacement (like the paper's Table 3); a figure like the paper's Figure 7
per cylinder; a params YAML for the SMC controllers (``--params``); the estimates as JSON
(``--json``): ``{"left": {"rls": {"a1": .., "a2": .., "a3": .., "b1": .., "d": ..},
"bcrls": {..}, "improved": {..}}, "right": {..}}``.

No ROS import: runs anywhere numpy, scipy, rosbags and matplotlib are installed.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from segment_lift_ros import names
from segment_lift_ros.core.identification import (METHODS, ArxStructure, EstimatorConfig,
                                                  effective_current, predict_one_step, rmse,
                                                  run_estimator, simulate, simulation_fit)
from segment_lift_ros.core.model_conversion import (ValidityLimits, discrete_to_continuous,
                                                    model_is_valid)
from segment_lift_ros.core.preprocessing import DENOISERS as PREPROCESS

TOPIC_Y = names.FILTERED_DISPLACEMENT     # identified output: the filtered displacement
TOPIC_U = names.VALVE_COMMAND             # identified input: the valve current


class IdentifyError(ValueError):
    """The input cannot be identified; the reason is in the text."""


@dataclass
class IdentificationData:
    """A uniformly sampled record: ``t`` (N,) s, ``u`` (N, 2) A applied over [t_k, t_k+dt),
    ``y`` (N, 2) m used for identification, ``y_measured`` (N, 2) m as recorded."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    source: str
    y_measured: np.ndarray | None = None
    notes: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.y_measured is None:
            self.y_measured = self.y.copy()


# --- input ------------------------------------------------------------------------------

def resample(t_y: np.ndarray, y: np.ndarray, t_u: np.ndarray, u: np.ndarray,
             dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Uniform grid of period dt over the span of both series: y held (last sample at or
    before t_k), u averaged over [t_k, t_k + dt) as the held step function it is."""
    t_y, t_u = np.asarray(t_y, float), np.asarray(t_u, float)
    start, stop = max(t_y[0], t_u[0]), t_y[-1]
    if stop - start < 10 * dt:
        raise IdentifyError(f'the record spans {stop - start:.3f} s: too short for dt={dt} s')
    n = int(math.floor((stop - start) / dt + 1e-6)) + 1
    grid = start + dt * np.arange(n)
    iy = np.searchsorted(t_y, grid + 1e-9 * dt, side='right') - 1
    y_grid = np.asarray(y, float)[np.clip(iy, 0, None)]
    # Integral of the held u: cumulative area at each command stamp, then interpolate.
    u = np.asarray(u, float)
    widths = np.diff(np.append(t_u, max(t_u[-1], grid[-1] + dt)))
    area = np.vstack([np.zeros((1, u.shape[1])), np.cumsum(u * widths[:, None], axis=0)])
    edges = np.append(t_u, t_u[-1] + widths[-1])

    def integral(times: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(times, edges, area[:, j]) for j in range(u.shape[1])])

    u_grid = (integral(grid + dt) - integral(grid)) / dt
    return grid - grid[0], u_grid, y_grid


def load_csv(path: Path, dt: float | None = None) -> IdentificationData:
    """CSV with a header naming t, u_left, y_left, u_right, y_right (any order)."""
    try:
        table = np.genfromtxt(path, delimiter=',', names=True, dtype=float, encoding='utf-8')
    except (OSError, ValueError) as exc:
        raise IdentifyError(f'{path}: cannot read CSV: {exc}') from exc
    needed = ('t', 'u_left', 'y_left', 'u_right', 'y_right')
    columns = table.dtype.names or ()
    missing = [c for c in needed if c not in columns]
    if missing:
        raise IdentifyError(f'{path}: CSV lacks columns {missing} (has {list(columns)})')
    table = np.atleast_1d(table)
    t = table['t']
    u = np.column_stack([table['u_left'], table['u_right']])
    y = np.column_stack([table['y_left'], table['y_right']])
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentifyError(f'{path}: CSV holds non-numeric, NaN or inf values')
    if np.any(np.diff(t) <= 0):
        raise IdentifyError(f'{path}: t must increase strictly')
    period = float(np.round(np.median(np.diff(t)), 9)) if dt is None else dt
    grid, u_grid, y_grid = resample(t, y, t, u, period)
    return IdentificationData(grid, u_grid, y_grid, period, str(path))


def load_bag(path: Path, dt: float, namespace: str | None = None) -> IdentificationData:
    """A rosbag2 bag: filtered displacement and valve command (rosbags reader)."""
    from segment_lift_ros.bagio import BagDataError, joint_series, read_topic_messages

    try:
        bag = read_topic_messages(path, (TOPIC_Y, TOPIC_U), namespace=namespace,
                                  anchors=(TOPIC_Y,))
    except BagDataError as exc:
        raise IdentifyError(str(exc)) from exc
    for topic in (TOPIC_Y, TOPIC_U):
        if not bag.records[topic]:
            raise IdentifyError(f'{bag.path}: no messages on {bag.topic(topic)}')
    ys = joint_series(bag.records[TOPIC_Y], names.JOINT_NAMES, bag.topic(TOPIC_Y), bag.skips)
    us = joint_series(bag.records[TOPIC_U], names.JOINT_NAMES, bag.topic(TOPIC_U), bag.skips)
    y_ok = np.all(np.isfinite(ys.position), axis=1)
    u_ok = np.all(np.isfinite(us.effort), axis=1)
    if y_ok.sum() < 20 or u_ok.sum() < 2:
        raise IdentifyError(f'{bag.path}: too few usable samples ({y_ok.sum()} displacements '
                            f'with position, {u_ok.sum()} valve commands with effort)')
    t0 = min(ys.stamp_ns[y_ok][0], us.stamp_ns[u_ok][0])
    grid, u_grid, y_grid = resample((ys.stamp_ns[y_ok] - t0) * 1e-9, ys.position[y_ok],
                                    (us.stamp_ns[u_ok] - t0) * 1e-9, us.effort[u_ok], dt)
    data = IdentificationData(grid, u_grid, y_grid, dt, str(bag.path))
    data.notes += [f'skipped {n} messages: {reason}' for reason, n in bag.skips.items()]
    gaps = np.diff(ys.stamp_ns[y_ok]) * 1e-9 > 1.5 * dt
    if gaps.any():
        data.notes.append(f'{int(gaps.sum())} gaps longer than 1.5 dt in {TOPIC_Y}: the '
                          'displacement is held across them')
    return data


def load(path: str | Path, dt: float | None = 0.01, namespace: str | None = None
         ) -> IdentificationData:
    path = Path(path)
    if path.suffix.lower() == '.csv':
        return load_csv(path, dt)
    return load_bag(path, 0.01 if dt is None else dt, namespace)


# --- pre-processing ---------------------------------------------------------------------

def preprocess(data: IdentificationData, mode: str, cutoff: float | None = None
               ) -> IdentificationData:
    """The displacement processed by ``mode`` (PREPROCESS); u and y_measured unchanged."""
    from segment_lift_ros.core import preprocessing
    if mode not in PREPROCESS:
        raise IdentifyError(f'preprocess must be one of {PREPROCESS}, got {mode!r}')
    if mode == 'none':
        return data
    fs = 1.0 / data.dt
    fc = cutoff if cutoff is not None else preprocessing.default_cutoff(fs)
    y = preprocessing.denoise(data.y, fs, mode, fc)
    out = replace(data, y=y, y_measured=data.y_measured)
    out.notes = data.notes + [f'pre-processing: {mode} (cut-off {fc:.3g} Hz)']
    return out


# --- identification ---------------------------------------------------------------------

@dataclass
class MethodResult:
    theta: np.ndarray             # [a1, a2, a3, b1, d]
    history: np.ndarray           # estimate after each training sample
    rmse_one_step: float          # m, held-back data
    rmse_free_run: float          # m, held-back data
    fit: float                    # free-run fit on held-back data (1 = perfect)
    valid: bool
    reason: str
    prediction: np.ndarray        # free-run simulation over the whole record (m)


def identify(data: IdentificationData, methods: Sequence[str] = METHODS,
             config: EstimatorConfig | None = None, holdout: float = 0.3,
             limits: ValidityLimits = ValidityLimits()) -> dict[str, dict[str, MethodResult]]:
    """Each method on each side: estimate on the first ``1 - holdout``, score on the rest."""
    config = config or EstimatorConfig(structure=ArxStructure(estimate_d=True), u_scale=0.04,
                                       p0=1e10, forgetting_factor=1.0)
    structure = config.structure
    if not structure.is_eq7:
        raise IdentifyError('the tool reports eq. 7 models: use na <= 3, nb = 1, delay = 1')
    if not 0.05 <= holdout <= 0.9:
        raise IdentifyError(f'holdout must be in [0.05, 0.9], got {holdout}')
    n = len(data.t)
    split = int(round(n * (1 - holdout)))
    if split < 50 or n - split < 20:
        raise IdentifyError(f'{n} samples are too few for a {holdout:.0%} hold-out')
    results: dict[str, dict[str, MethodResult]] = {}
    for j, side in enumerate(names.SIDES):
        u, y, y_meas = data.u[:, j], data.y[:, j], data.y_measured[:, j]
        results[side] = {}
        for method in methods:
            run = run_estimator(method, u[:split], y[:split], config)
            theta = structure.to_model_vector(run.theta)
            history = np.array([structure.to_model_vector(h) for h in run.history])
            full = ArxStructure(na=3, nb=1, delay=1, estimate_d=True)
            u_val, y_val, meas_val = u[split:], y[split:], y_meas[split:]
            one_step = predict_one_step(theta, u_val, y_val, full)
            free_run = simulate(theta, u_val, y_val, full)
            fit = simulation_fit(theta, u_val, y_val, full)
            skip = 3                                          # initial conditions
            valid, reason = model_is_valid(theta, data.dt, fit, limits)
            with np.errstate(all='ignore'):
                prediction = simulate(theta, u, y, full)
            results[side][method] = MethodResult(
                theta=theta, history=history,
                rmse_one_step=rmse(one_step[skip:], meas_val[skip:]),
                rmse_free_run=rmse(free_run[skip:], meas_val[skip:]),
                fit=fit, valid=valid, reason=reason, prediction=prediction)
    return results


def format_table(results: dict[str, dict[str, MethodResult]]) -> str:
    """Parameters and held-back RMSE per side and method (cf. the paper's Tables 2, 3)."""
    lines = [f'{"side":<6} {"method":<9}' + ''.join(f'{f:>12}' for f in names.MODEL_FIELDS)
             + f'{"1-step mm":>11}{"free-run mm":>12}{"fit":>8}  valid']
    for side, by_method in results.items():
        for method, r in by_method.items():
            lines.append(f'{side:<6} {method:<9}' + ''.join(f'{v:12.6g}' for v in r.theta)
                         + f'{r.rmse_one_step * 1e3:11.4f}{r.rmse_free_run * 1e3:12.4f}'
                         + f'{r.fit:8.3f}  {"yes" if r.valid else "no: " + r.reason}')
    return '\n'.join(lines)


def estimates_json(results: dict[str, dict[str, MethodResult]]) -> dict:
    return {side: {method: {f: float(v) for f, v in zip(names.MODEL_FIELDS, r.theta)}
                   for method, r in by_method.items()} for side, by_method in results.items()}


def controller_parameters(theta: np.ndarray, dt: float) -> dict[str, float]:
    """The SMC nominal model (core.methods: velocity_gain, model_bandwidth, model_damping)
    from model (7): eq. 16 via :func:`discrete_to_continuous`, factored as
    (s − s_slow)(s² + 2ζωs + ω²) with s_slow the real pole nearest 0 taken as the integrator.
    Also returns the continuous coefficients and s_slow for the record."""
    model = discrete_to_continuous(theta, dt)
    poles = np.roots(model.denominator)
    real = [p for p in poles if abs(p.imag) < 1e-9 * max(abs(p), 1.0)]
    if not real:
        raise IdentifyError('model (16) has no real pole to act as the integrator')
    slow = min(real, key=lambda p: abs(p))
    others = np.delete(poles, int(np.argmin(np.abs(poles - slow))))
    omega2 = float(np.real(np.prod(-others)))
    two_zeta_omega = float(np.real(-np.sum(others)))
    if omega2 <= 0:
        raise IdentifyError(f'model poles {poles} do not factor as integrator x stable pair')
    omega = math.sqrt(omega2)
    return dict(velocity_gain=model.bb0 / omega2, model_bandwidth=omega,
                model_damping=two_zeta_omega / (2 * omega), slow_pole=float(np.real(slow)),
                aa0=model.aa0, aa1=model.aa1, aa2=model.aa2, bb0=model.bb0, dc=model.dc)


def params_yaml(results: dict[str, dict[str, MethodResult]], dt: float, method: str,
                source: str) -> str:
    """A ROS 2 params file setting the SMC controllers' nominal model from ``method``."""
    import yaml
    lines = [f'# Identified by `segment-lift identify` from {source} ({method}, dt = {dt} s).',
             '# Load after the suite params: --params-file <this file>. Model (7) and (16) per',
             '# side are recorded in the comments; the controllers read the nominal-model keys.']
    nodes = {}
    for side, by_method in results.items():
        r = by_method[method]
        if not r.valid:
            lines.append(f'# {side}: identified model not valid ({r.reason}): not written')
            continue
        try:
            p = controller_parameters(r.theta, dt)
        except (ValueError, IdentifyError) as exc:
            lines.append(f'# {side}: cannot convert ({exc}): not written')
            continue
        lines.append(f'# {side}: theta [a1 a2 a3 b1 d] = '
                     + ' '.join(f'{v:.9g}' for v in r.theta))
        lines.append(f'# {side}: aa0 {p["aa0"]:.6g} aa1 {p["aa1"]:.6g} aa2 {p["aa2"]:.6g} '
                     f'bb0 {p["bb0"]:.6g} dc {p["dc"]:.6g}; slow pole {p["slow_pole"]:.4g} rad/s '
                     'taken as the integrator')
        nodes[f'/**/smc_{side}'] = {'ros__parameters': {
            'velocity_gain': round(p['velocity_gain'], 6),
            'model_bandwidth': round(p['model_bandwidth'], 6),
            'model_damping': round(p['model_damping'], 6)}}
    return '\n'.join(lines) + '\n' + (yaml.safe_dump(nodes, sort_keys=False) if nodes else '')


def plot(data: IdentificationData, results: dict[str, dict[str, MethodResult]],
         out_dir: Path, holdout_start: float) -> list[Path]:
    """Per side, like the paper's Figure 7: (a) output and input, (b)–(d) each method's
    free-run simulation against the measured displacement."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    paths = []
    out_dir.mkdir(parents=True, exist_ok=True)
    for j, side in enumerate(names.SIDES):
        methods = list(results[side])
        fig = Figure(figsize=(9.0, 2.2 * (2 + len(methods))), dpi=100, layout='constrained')
        FigureCanvasAgg(fig)
        axes = fig.subplots(2 + len(methods), 1, sharex=True)
        fig.suptitle(f'{side} cylinder: identification ({Path(data.source).name})')
        axes[0].plot(data.t, data.y_measured[:, j] * 1e3, lw=0.6, label='measured')
        if not np.array_equal(data.y, data.y_measured):
            axes[0].plot(data.t, data.y[:, j] * 1e3, lw=0.8, label='pre-processed')
        axes[0].set_ylabel('(a) y (mm)')
        axes[0].legend(loc='best', fontsize=8)
        axes[1].step(data.t, data.u[:, j] * 1e3, where='post', lw=0.6, color='k')
        axes[1].set_ylabel('(a) u (mA)')
        for ax, (label, method) in zip(axes[2:], zip('bcdefg', methods)):
            r = results[side][method]
            ax.plot(data.t, data.y_measured[:, j] * 1e3, lw=0.6, color='0.5', label='actual')
            ax.plot(data.t, r.prediction * 1e3, lw=0.9,
                    label=f'{method} free run (held-back RMSE {r.rmse_free_run * 1e3:.3g} mm)')
            ax.set_ylabel(f'({label}) y (mm)')
            ax.legend(loc='best', fontsize=8)
        for ax in axes:
            ax.axvline(holdout_start, color='r', lw=0.6, ls='--')
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel('time (s)  (dashed: start of held-back data)')
        path = out_dir / f'identification_{side}.png'
        fig.savefig(path)
        paths.append(path)
    return paths


# --- command line -----------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='segment-lift identify', description=__doc__.split('\n')[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('input', help='bag directory or CSV (t, u_left, y_left, u_right, y_right)')
    p.add_argument('--dt', type=float, default=None,
                   help='sample period of the identification grid (s); default 0.01 for a '
                        'bag, the median CSV step for a CSV')
    p.add_argument('--namespace', default=None, help='bag topic namespace (default: detected)')
    p.add_argument('--preprocess', choices=PREPROCESS, default='none',
                   help='displacement pre-processing before identification')
    p.add_argument('--cutoff', type=float, default=None,
                   help='low-pass cut-off (Hz) for lowpass/causal/paper (default fs/8)')
    p.add_argument('--methods', default=','.join(METHODS), help='comma-separated estimators')
    p.add_argument('--forgetting-factor', type=float, default=1.0,
                   help='λ of the estimators; 1 suits one time-invariant record, < 1 a '
                        'record whose plant drifts')
    p.add_argument('--window', type=int, default=20, help='moving-window mean (improved)')
    p.add_argument('--no-d', action='store_true', help='do not estimate the disturbance d')
    p.add_argument('--p0', type=float, default=1e10,
                   help='initial covariance scale; a weak prior, as the window-mean '
                        'regressors are nearly collinear')
    p.add_argument('--u-scale', type=float, default=0.04, help='input scaling (A)')
    p.add_argument('--outlier-threshold', type=float, default=None,
                   help='reject samples beyond this many innovation RMS (default off)')
    p.add_argument('--dead-zone', type=float, nargs=2, default=None, metavar=('LEFT', 'RIGHT'),
                   help='valve dead zones (A) removed from the commands before identification '
                        '(sign(u)·max(|u|-dz, 0)): b1 per ampere beyond the dead zone, as '
                        'velocity_gain')
    p.add_argument('--holdout', type=float, default=0.3, help='fraction held back for scoring')
    p.add_argument('--min-fit', type=float, default=ValidityLimits().min_fit,
                   help='free-run fit a model needs to be valid')
    p.add_argument('--json', type=Path, default=None, help='write the estimates as JSON')
    p.add_argument('--params', type=Path, default=None,
                   help='write a params YAML for the SMC controllers')
    p.add_argument('--params-method', choices=METHODS, default='improved',
                   help='which estimate the params YAML uses')
    p.add_argument('--plot-dir', type=Path, default=None, help='write the Figure-7-like PNGs')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    methods = [m.strip() for m in args.methods.split(',') if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        print(f'identify: unknown methods {unknown} (known: {METHODS})', file=sys.stderr)
        return 2
    try:
        config = EstimatorConfig(structure=ArxStructure(estimate_d=not args.no_d),
                                 forgetting_factor=args.forgetting_factor, window=args.window,
                                 p0=args.p0, u_scale=args.u_scale,
                                 outlier_threshold=args.outlier_threshold)
        if args.dt is not None and not args.dt > 0:
            raise IdentifyError(f'--dt must be > 0, got {args.dt}')
        data = load(args.input, args.dt, args.namespace)
        if args.dead_zone is not None:
            data.u = effective_current(data.u, np.asarray(args.dead_zone))
            data.notes.append(f'dead zones {args.dead_zone} A removed from the commands')
        data = preprocess(data, args.preprocess, args.cutoff)
        limits = ValidityLimits(min_fit=args.min_fit)
        results = identify(data, methods, config, args.holdout, limits)
    except (IdentifyError, ValueError) as exc:
        print(f'identify: {exc}', file=sys.stderr)
        return 1
    print(f'{data.source}: {len(data.t)} samples, dt = {data.dt} s, '
          f'held back {args.holdout:.0%} for scoring')
    for note in data.notes:
        print(f'  note: {note}')
    print(format_table(results))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(estimates_json(results), indent=2) + '\n')
        print(f'estimates: {args.json}')
    if args.params is not None:
        if args.params_method not in methods:
            print(f'identify: --params-method {args.params_method} was not run', file=sys.stderr)
            return 1
        args.params.parent.mkdir(parents=True, exist_ok=True)
        args.params.write_text(params_yaml(results, data.dt, args.params_method, data.source))
        print(f'params: {args.params}')
    if args.plot_dir is not None:
        split_t = float(data.t[int(round(len(data.t) * (1 - args.holdout)))])
        for path in plot(data, results, args.plot_dir, split_t):
            print(f'figure: {path}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
