"""Benchmark of the identification and pre-processing cores (prints figures; not a test).

    python -m segment_lift_ros.tools.bench_identification [--sections ...] [--seeds N]

Sections:
  arx        the estimator comparison on a known third-order ARX system with white output
             noise (bias of RLS-FF, BCRLS-FF, improved), with and without outliers
  estimators updates/s of each estimator (streaming ``step``)
  pipeline   the paper's pre-processing on 6,000 and 60,000 samples × 2 channels: time per
             stage and peak memory (each size in a fresh process: RSS high-water mark and
             tracemalloc peak); the numba JIT warm-up is reported separately
  compare    identification on 10 Hz noisy bench-like data (``bench_like_record``) after no
             pre-processing, the paper's pipeline, median + zero-phase low-pass and the causal
             alternative: held-back free-run and one-step RMSE against the true displacement
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np
from scipy.signal import lfilter

from segment_lift_ros.core.identification import (METHODS, ArxStructure, EstimatorConfig,
                                                  make_estimator, predict_one_step, rmse,
                                                  run_estimator, simulate)
from segment_lift_ros.core.model_conversion import ContinuousModel, continuous_to_discrete

SECTIONS = ('arx', 'estimators', 'pipeline', 'compare')
BENCH_FS = 10.0          # the bench samples the displacement every 0.1 s (docs/design.md §4)


def cylinder_model(omega: float, velocity_gain: float, damping: float = 0.7,
                   dt: float = 1.0 / BENCH_FS) -> np.ndarray:
    """Model (7) of K_v ω²/(s(s² + 2ζωs + ω²)) sampled with ZOH at dt."""
    den = np.polymul([1.0, 0.0], [1.0, 2 * damping * omega, omega ** 2])
    return continuous_to_discrete(ContinuousModel(den[3], den[2], den[1],
                                                  velocity_gain * omega ** 2), dt)


def bench_like_record(seed: int, n: int = 3000) -> dict[str, np.ndarray]:
    """10 Hz test-bench-like data for both cylinders.

    Plant: integrating cylinders, speed 4.4 / 3.5 m/s per A behind a 6 / 8 rad/s, ζ 0.7 lag
    (≈ 13 mm/s at 3 mA, the bench's lift speed). Input: ±3 mA PRBS held 1 s. Measurement:
    0.5 mm white noise + 0.4 mm structural vibration at 3.1 Hz + 0.5 % spikes of ±5 mm.
    Returns u (n, 2) A, y_true and y (n, 2) m, theta (2, 5) and fs.
    """
    rng = np.random.default_rng(seed)
    thetas = [cylinder_model(6.0, 4.4), cylinder_model(8.0, 3.5)]
    t = np.arange(n) / BENCH_FS
    u, y_true, y = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    for j, theta in enumerate(thetas):
        u[:, j] = np.repeat(rng.choice([-0.003, 0.003], size=n // 10 + 1), 10)[:n]
        y_true[:, j] = 0.3 + lfilter([0.0, theta[3]], np.r_[1.0, theta[:3]], u[:, j])
        noise = 0.5e-3 * rng.standard_normal(n) + 0.4e-3 * np.sin(2 * np.pi * 3.1 * t + j)
        spikes = np.zeros(n)
        idx = rng.choice(n, n // 200, replace=False)
        spikes[idx] = rng.choice([-1.0, 1.0], idx.size) * 5e-3
        y[:, j] = y_true[:, j] + noise + spikes
    return dict(u=u, y_true=y_true, y=y, theta=np.array(thetas), fs=BENCH_FS)


def preprocess_alternatives(y: np.ndarray, fs: float) -> dict[str, np.ndarray]:
    """``y`` (N, 2) under every denoising mode of ``preprocessing.denoise``."""
    from segment_lift_ros.core import preprocessing as pp
    return {mode: pp.denoise(y, fs, mode) for mode in pp.DENOISERS}


def held_back_errors(u: np.ndarray, y_used: np.ndarray, y_true: np.ndarray, method: str,
                     config: EstimatorConfig, holdout: float = 0.3) -> tuple[float, float]:
    """(free-run, one-step) RMSE (m) on the held-back part against the true displacement."""
    n = len(u)
    split = int(round(n * (1 - holdout)))
    theta = run_estimator(method, u[:split], y_used[:split], config, keep_history=False).theta
    s = config.structure
    theta5 = s.to_model_vector(theta)
    full = ArxStructure(estimate_d=True)
    with np.errstate(all='ignore'):
        free = simulate(theta5, u[split:], y_used[split:], full)
        one = predict_one_step(theta5, u[split:], y_used[split:], full)
        return (rmse(free[3:], y_true[split + 3:]), rmse(one[3:], y_true[split + 3:]))


OFFLINE = EstimatorConfig(structure=ArxStructure(estimate_d=True), forgetting_factor=1.0,
                          u_scale=0.04, p0=1e10, window=20)


# --- sections -------------------------------------------------------------------------------

def section_arx(seeds: int) -> None:
    print('\n== ARX y(k) - 2.1 y(k-1) + 1.58 y(k-2) - 0.45 y(k-3) = 0.5 u(k-1), white output '
          'noise σ = 0.3 (output std ≈ 8), 20,000 samples, λ = 0.9999, W = 20')
    truth = np.array([-2.1, 1.58, -0.45, 0.5])
    config = EstimatorConfig(forgetting_factor=0.9999, window=20)
    print(f'{"seed":>4} {"method":<9}' + ''.join(f'{n:>9}' for n in ('a1', 'a2', 'a3', 'b1'))
          + f'{"max err":>9}{"w/ 1% spikes":>14}')
    for seed in range(seeds):
        rng = np.random.default_rng(7 + seed)
        n = 20_000
        u = np.repeat(rng.choice([-1.0, 1.0], size=n // 5 + 1), 5)[:n]
        y = lfilter([0.0, 0.5], np.r_[1.0, truth[:3]], u) + 0.3 * rng.standard_normal(n)
        spikes = y.copy()
        idx = rng.choice(n, n // 100, replace=False)
        spikes[idx] += rng.choice([-1.0, 1.0], idx.size) * 6.0
        for method in METHODS:
            theta = run_estimator(method, u, y, config, keep_history=False).theta
            spiky = run_estimator(method, u, spikes, config, keep_history=False).theta
            err = np.max(np.abs(theta - truth) / np.abs(truth))
            err_s = np.max(np.abs(spiky - truth) / np.abs(truth))
            print(f'{seed:>4} {method:<9}' + ''.join(f'{v:9.4f}' for v in theta)
                  + f'{err:9.1%}{err_s:14.1%}')


def section_estimators() -> None:
    print('\n== estimator speed (streaming step(), na=3 nb=1 d, one core)')
    rng = np.random.default_rng(0)
    n = 20_000
    u = rng.standard_normal(n)
    y = lfilter([0.0, 0.5], [1.0, -2.1, 1.58, -0.45], u) + 0.1 * rng.standard_normal(n)
    for method in METHODS:
        config = EstimatorConfig(structure=ArxStructure(estimate_d=True), window=20)
        est = make_estimator(method, config)
        start = time.perf_counter()
        for k in range(n):
            est.step(y[k], u[k - 1] if k else None)
        elapsed = time.perf_counter() - start
        print(f'  {method:<9} {n / elapsed:10.0f} updates/s  ({elapsed / n * 1e6:.1f} µs each)')


def _pipeline_child(n: int) -> dict:
    """Run in a fresh process: JIT warm-up, then the pipeline on (n, 2) samples."""
    from segment_lift_ros.core import preprocessing as pp
    from segment_lift_ros.core.tvfemd import tvf_emd
    start = time.perf_counter()              # numba kernels: compile or load from cache
    tiny = np.sin(np.arange(256) * 0.3) + np.arange(256) * 1e-3
    tvf_emd(tiny, 3)
    pp.paper_pipeline(np.column_stack([tiny, tiny]), 10.0)
    warm = time.perf_counter() - start
    record = bench_like_record(1, n)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    result = pp.paper_pipeline(record['y'], record['fs'])
    elapsed = time.perf_counter() - start
    rss_after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()                      # second run: allocation peak (slower, traced)
    pp.paper_pipeline(record['y'], record['fs'])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    error = float(np.sqrt(np.mean((result.y - record['y_true']) ** 2)))
    raw = float(np.sqrt(np.mean((record['y'] - record['y_true']) ** 2)))
    return dict(n=n, seconds=elapsed, warmup=warm, timings=result.timings,
                traced_peak_mb=peak / 2 ** 20, rss_mb=rss_after / 1024,
                rss_before_mb=rss_before / 1024, error_mm=error * 1e3, raw_mm=raw * 1e3,
                selected=result.selected_imf,
                centre_hz=[round(float(f), 4) for f in result.centre_frequencies])


def section_pipeline(sizes=(6_000, 60_000)) -> None:
    print('\n== paper pre-processing, 2 channels (fresh process per size)')
    for n in sizes:
        out = subprocess.run([sys.executable, '-m', 'segment_lift_ros.tools.bench_identification',
                              '--child', str(n)],
                             capture_output=True, text=True, check=False)
        if out.returncode != 0:
            print(f'  n={n}: child failed:\n{out.stderr[-2000:]}')
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        stages = ', '.join(f'{k} {v:.2f} s' for k, v in r['timings'].items())
        print(f'  n={n:>6} x 2: {r["seconds"]:.2f} s ({stages}); JIT warm-up '
              f'{r["warmup"]:.2f} s; peak traced {r["traced_peak_mb"]:.0f} MB, RSS high-water '
              f'{r["rss_mb"]:.0f} MB (before the run {r["rss_before_mb"]:.0f} MB); '
              f'RMS error vs truth {r["error_mm"]:.3f} mm (raw {r["raw_mm"]:.3f} mm); '
              f'max-kurtosis IMF {r["selected"]}; MVMD centres {r["centre_hz"]} Hz')


def section_compare(seeds: int, n: int = 3000) -> None:
    print(f'\n== identification on 10 Hz bench-like data ({seeds} seeds x 2 cylinders, '
          f'{n} samples, 30 % held back, λ = 1): RMSE vs the true displacement, mm')
    rows: dict[tuple[str, str], list[tuple[float, float]]] = {}
    denoise: dict[str, list[float]] = {}
    for seed in range(seeds):
        record = bench_like_record(seed, n)
        for name, y_used in preprocess_alternatives(record['y'], record['fs']).items():
            denoise.setdefault(name, []).append(
                float(np.sqrt(np.mean((y_used - record['y_true']) ** 2))))
            for method in METHODS:
                for j in range(2):
                    rows.setdefault((name, method), []).append(held_back_errors(
                        record['u'][:, j], y_used[:, j], record['y_true'][:, j], method,
                        OFFLINE))
    print(f'  {"pre-processing":<14}{"signal RMS err":>15}' + ''.join(
        f'{m + " free/1-step":>26}' for m in METHODS))
    for name in denoise:
        cells = []
        for method in METHODS:
            v = np.array(rows[(name, method)]) * 1e3
            cells.append(f'{np.median(v[:, 0]):12.2f} /{np.median(v[:, 1]):8.3f}   ')
        print(f'  {name:<14}{np.mean(denoise[name]) * 1e3:15.3f}' + ''.join(
            f'{c:>26}' for c in cells))
    print('  (medians over seeds and cylinders; free = free-run simulation, 1-step = one-step '
          'prediction)')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='bench_identification', description=__doc__)
    parser.add_argument('--sections', default=','.join(SECTIONS))
    parser.add_argument('--seeds', type=int, default=4)
    parser.add_argument('--child', type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    if args.child is not None:
        print(json.dumps(_pipeline_child(args.child)))
        return 0
    sections = [s.strip() for s in args.sections.split(',') if s.strip()]
    unknown = [s for s in sections if s not in SECTIONS]
    if unknown:
        print(f'unknown sections {unknown} (known: {SECTIONS})', file=sys.stderr)
        return 2
    for section in sections:
        if section == 'arx':
            section_arx(args.seeds)
        elif section == 'estimators':
            section_estimators()
        elif section == 'pipeline':
            section_pipeline()
        else:
            section_compare(args.seeds)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
