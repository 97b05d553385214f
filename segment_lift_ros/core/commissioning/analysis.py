"""Identification from a commissioning record: the valve-cylinder model and the sensor.

**Sensor.** The reading of a slow sensor changes only when it samples: the sample period is
the commonest number of control periods between changes (of either cylinder), and the fresh
readings are those at that phase (every reading for a sensor as fast as the loop). Its
quality is the share of changes that fall on that grid. The noise σ comes from the second
differences of the fresh readings of the quiet hold (zero current, before the first
stimulus) after its first quarter, so a creeping or settling segment drops out, spikes left
out (``plan.noise_deviation``); its relative standard error is ≈ 1/√(2m/2.4) for m
(correlated) differences.

**Valve-cylinder model** per cylinder, direction d = +1 extend, −1 retract, fitted to the
fresh readings (the plant's own valve model, ``core/hydraulics.py``, reduced to its speed)::

    x(t) = spool, a first-order lag (time constant τ, "lag") of the normalised command
           i(t − D)/I_r delayed by D ("delay": command → motion, beyond the lag)
    u_eff = d · I_r · max(d·x − w_d/I_r, 0) / (1 − w_d/I_r)   (w_d = dead zone, A)
    ẏ = K_d · u_eff                                           (K_d = velocity gain, m/(s·A))
    y(t_k) = y_0,j + K_d ∫ u_eff dt                           (one y_0 per stimulus window j)

u_eff is the project's effective current (``core/deadzone.py``), and K_d per ampere of it.
The reported velocity gain is K_d/(1 − w_d/I_r), per ampere of valve current *beyond* the dead
zone (u_eff grows by 1/(1 − w_d/I_r) per ampere beyond it): the ``velocity_gain`` that
``core.methods`` expects (its demand reaches the valve as u(1 − w/I_r) beyond the dead zone,
``methods.demand_gain_factor``); K_d itself would leave the controllers' model 8 % low on the
bench (8.08 against 8.78 m/(s·A)), which doubles the final error after commissioning. K and w
are per direction; D and τ belong to the valve's spool drive, which moves it both ways, and
are fitted jointly over both directions (each weighted by its own residual deviation, so a
direction that judders, e.g. lowering on the balance valve, does not pull them); they are
reported for both directions. The model is integrated on a grid of a tenth of the control
period with the command held over each period (as applied); D enters by interpolating the
lag's response between grid points, so the fit is smooth in D. K and the y_0 enter linearly
and are solved for at every (w, D, τ) (variable projection); (w_extend, w_retract, D, τ) by
bounded least squares from four starts. The start of each window (motion from rest:
breakaway, the balance valve cracking, the cap chamber filling) and the ramp are left out of
the residual: the fit uses the fresh readings from ``FIT_SKIP`` after the first level of a
window to ``FIT_TAIL`` after its last.

What D measures: command to *motion*, so it takes in the rise of the lightly damped hydraulic
mode and the Stribeck breakaway as well as the valve's transport delay; D + τ, the loop's
dead time, is the better determined figure (the design rule uses only the sum).

**Quality** of each figure, 0..1: a · 1 / (1 + (σ_p / tol)²) with σ_p the figure's standard
error from the fit ((Jᵀ W J)⁻¹, W the inverse residual variance of each direction), tol its
tolerance (K: 5 %, w: 0.25 mA, D and τ: 5 ms) and a = min(1, (2 σ_sensor / s)²) the model's
adequacy (1 while the residual deviation s is no larger than twice the sensor noise). The
dead zone's quality is cut to a third when the fitted w exceeds the current at which the ramp
saw motion (it cannot). A slow sensor leaves D and τ less well separated: their qualities
say so. The qualities are statistical: they do not see the bias of the unmodelled hydraulic
mode and friction (a few ms on D and τ, a few % on K of a 10 Hz sensor far up the stroke).

**Hydraulic frequency** (a sensor at least as fast as 25 Hz): the largest peak of the fit
residual's spectrum (Welch, 128-sample Hann segments) between 3 Hz and 0.45/T_s, reported when
it stands out ≥ 8 times above the median of that band (a lightly damped hydraulic mode, or a
balance-valve oscillation while lowering near it: 124 rad/s against the linearised
164 rad/s of the loaded nominal plant at 0.5 m; not seen at 0.25 m). A mode above the
sensor's Nyquist frequency would alias: its figure is only as good as its quality says.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from .plan import SIDES, CommissioningConfig, noise_deviation

DIRECTIONS = ('extend', 'retract')
SUBSTEPS = 10                 # model grid per control period
FIT_SKIP = 0.3                # s after the first level of a window before the fit starts
FIT_TAIL = 0.2                # s after the last level of a window the fit still uses
SEGMENT = 128                 # samples per Welch segment of the residual spectrum
DRIFT_KNOTS = 0.0             # s between the knots of the drift nuisance (0: offset only)
TOLERANCE = {'velocity_gain': 0.05, 'dead_zone': 2.5e-4, 'delay': 0.005, 'lag': 0.005}
_UNITS = {'velocity_gain': ('m/(s·A)', 1.0), 'dead_zone': ('mA', 1e3), 'delay': ('ms', 1e3),
          'lag': ('ms', 1e3)}


def _nested() -> dict:
    return {side: {d: (math.nan, 0.0) for d in DIRECTIONS} for side in SIDES}


@dataclass
class CommissioningResult:
    """Identified figures, each as (value, quality 0..1); per cylinder and direction
    ``{'left': {'extend': (value, q), 'retract': ...}, 'right': ...}`` (SI units)."""

    velocity_gain: dict = field(default_factory=_nested)   # m/(s·A) beyond the dead zone
    dead_zone: dict = field(default_factory=_nested)       # A
    delay: dict = field(default_factory=_nested)           # s, command -> spool (beyond the lag)
    lag: dict = field(default_factory=_nested)             # s, first-order spool lag
    hydraulic_frequency: dict | None = None                # {'left': (rad/s, q), ...} or None
    sensor_period: tuple = (math.nan, 0.0)                 # (s, q)
    sensor_noise: tuple = (math.nan, 0.0)                  # (m std, q)
    onset: dict = field(default_factory=_nested)           # A where the ramp saw motion
    residual: dict = field(default_factory=_nested)        # m rms of the fit (and the
    #                                                        number of readings as "quality")
    period: float = 0.01                                   # s, control period of the record
    duration: float = 0.0                                  # s, length of the record

    FIGURES = ('velocity_gain', 'dead_zone', 'delay', 'lag')

    def describe(self) -> str:
        """One line per figure with its quality."""
        lines = [f'sensor period {self.sensor_period[0] * 1e3:.1f} ms (quality '
                 f'{self.sensor_period[1]:.2f}), noise {self.sensor_noise[0] * 1e6:.1f} um '
                 f'(quality {self.sensor_noise[1]:.2f}), record {self.duration:.1f} s']
        for name in self.FIGURES:
            unit, scale = _UNITS[name]
            for side in SIDES:
                for d in DIRECTIONS:
                    value, q = getattr(self, name)[side][d]
                    lines.append(f'{side} {d} {name.replace("_", " ")} {value * scale:.4g} '
                                 f'{unit} (quality {q:.2f})')
        for side in SIDES:
            found = (self.hydraulic_frequency or {}).get(side)
            lines.append(f'{side} hydraulic frequency ' + (
                f'{found[0]:.0f} rad/s = {found[0] / (2 * math.pi):.1f} Hz (quality '
                f'{found[1]:.2f})' if found else 'not seen in the data'))
        return '\n'.join(lines)

    def value(self, name: str, side: str, direction: str) -> float:
        return float(getattr(self, name)[side][direction][0])

    def quality(self, name: str, side: str, direction: str) -> float:
        return float(getattr(self, name)[side][direction][1])

    def record(self) -> dict:
        """The figures as plain numbers (floats, nested dicts) for a params file or a log:
        ``{name: {side: {direction: {'value': v, 'quality': q}}}}``; NaN becomes -1."""
        def pair(value, q):
            value = float(value)
            return {'value': value if math.isfinite(value) else -1.0, 'quality': float(q)}
        out: dict = {name: {side: {d: pair(*getattr(self, name)[side][d]) for d in DIRECTIONS}
                            for side in SIDES} for name in self.FIGURES + ('onset',)}
        out['hydraulic_frequency'] = {side: pair(*(self.hydraulic_frequency or {}).get(
            side, (-1.0, 0.0))) for side in SIDES}
        out['sensor_period'] = pair(*self.sensor_period)
        out['sensor_noise'] = pair(*self.sensor_noise)
        out['duration'] = float(self.duration)
        return out


def analyse(t: np.ndarray, current: np.ndarray, position: np.ndarray,
            config: CommissioningConfig) -> CommissioningResult:
    """Identify the plant from a commissioning record.

    ``t`` (N,) s; ``current`` (N, 2) A applied from t[k] to t[k+1]; ``position`` (N, 2) m raw
    readings at t[k] (held by a slow sensor, noisy, NaN where invalid). Returns the figures
    per cylinder and direction with their quality (module docstring)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    current = np.asarray(current, dtype=float).reshape(-1, 2)
    position = np.asarray(position, dtype=float).reshape(-1, 2)
    if not (t.size == current.shape[0] == position.shape[0]) or t.size < 10:
        raise ValueError(f'commissioning record needs N >= 10 rows of t, current (N, 2) and '
                         f'position (N, 2), got {t.shape}, {current.shape}, {position.shape}')
    result = CommissioningResult(period=float(config.period),
                                 duration=float(t[-1] - t[0] + config.period))
    fresh, period, q_period = sensor_samples(position, config.period)
    result.sensor_period = (period, q_period)
    moving = np.flatnonzero(np.any(current != 0, axis=1))
    quiet = slice(0, int(moving[0]) if moving.size else t.size)
    result.sensor_noise = sensor_noise(t[quiet], position[quiet], fresh[quiet])
    sigma = result.sensor_noise[0] if math.isfinite(result.sensor_noise[0]) else 5e-5
    spectra = {side: [] for side in SIDES}
    for i, side in enumerate(SIDES):
        fits = fit_cylinder(t, current[:, i], position[:, i], fresh[:, i], config, sigma)
        for name, fit in fits.items():
            for key in ('velocity_gain', 'dead_zone', 'delay', 'lag', 'onset', 'residual'):
                getattr(result, key)[side][name] = fit[key]
            spectra[side].extend(fit['chunks'])
    if period <= 0.04 + 1e-9:
        found = {side: peak for side in SIDES
                 if (peak := hydraulic_peak(spectra[side], period, SEGMENT)) is not None}
        result.hydraulic_frequency = found or None
    return result


# --- the sensor ---------------------------------------------------------------------------

def sensor_samples(position: np.ndarray, period: float) -> tuple[np.ndarray, float, float]:
    """(fresh (N, 2) bool, sample period s, quality): which readings are new samples."""
    valid = np.isfinite(position)
    previous = np.vstack([np.full((1, 2), np.nan), position[:-1]])
    changed = valid & (position != previous)
    changed[0] = valid[0]
    rows = np.flatnonzero(np.any(changed[1:], axis=1)) + 1
    if rows.size < 5:
        return valid, period, 0.0
    steps = np.diff(rows)
    values, counts = np.unique(steps, return_counts=True)
    m = int(values[np.argmax(counts)])
    phases, pcounts = np.unique(rows % m, return_counts=True)
    phase = int(phases[np.argmax(pcounts)])
    share = float(np.max(pcounts)) / rows.size
    confidence = min(1.0, rows.size / 20.0)
    if share >= 0.9:
        k = np.arange(position.shape[0])
        on_grid = ((k - phase) % m == 0)[:, None] & valid
        return on_grid, m * period, share * confidence
    # Not a whole number of control periods: the mean spacing, fresh = changed.
    return changed, float(np.mean(steps)) * period, 0.5 * share * confidence


def sensor_noise(t: np.ndarray, position: np.ndarray, fresh: np.ndarray) -> tuple[float, float]:
    """(σ m, quality) from the fresh readings of the quiet hold after its first quarter (the
    segment settled), both cylinders pooled (``plan.noise_deviation``)."""
    late = t >= t[0] + 0.25 * (t[-1] - t[0]) if t.size else np.zeros(0, dtype=bool)
    variances, n = [], 0
    for i in range(2):
        ys = position[fresh[:, i] & late, i]
        sigma = noise_deviation(ys)
        if math.isfinite(sigma):
            variances.append(sigma ** 2)
            n += ys.size - 2
    if not variances:
        return math.nan, 0.0
    # σ from m second differences (correlated: ≈ m/2.4 independent ones): relative
    # standard error ≈ 1/√(2 m/2.4)
    relative = 1.0 / math.sqrt(max(2.0 * n / 2.4, 1.0))
    return float(math.sqrt(np.mean(variances))), 1.0 / (1.0 + (relative / 0.3) ** 2)


# --- the valve-cylinder model ---------------------------------------------------------------

def stimulus_windows(current: np.ndarray, sign: float) -> list[tuple[int, int]]:
    """Row ranges [start, end) of the record that belong to direction ``sign``: from the first
    row with a current of that sign (either valve) to the first row with the opposite sign or
    the end (so the zeros after the last level, the stop, belong to the window)."""
    s = np.where(np.any(current * sign > 0, axis=1), sign,
                 np.where(np.any(current * sign < 0, axis=1), -sign, 0.0))
    windows = []
    k, n = 0, s.size
    while k < n:
        if s[k] == sign:
            start = k
            while k < n and s[k] != -sign:
                k += 1
            windows.append((start, k))
        else:
            k += 1
    return windows


def _levels(current: np.ndarray, start: int, end: int, min_rows: int = 5
            ) -> list[tuple[int, int]]:
    """Runs [a, b) of at least ``min_rows`` rows of one constant non-zero current."""
    runs, a = [], start
    for k in range(start + 1, end + 1):
        if k == end or current[k] != current[a]:
            if current[a] != 0 and k - a >= min_rows:
                runs.append((a, k))
            a = k
    return runs


class _Model:
    """Position response of one valve-cylinder to the recorded current over its windows."""

    def __init__(self, t, current, windows, sign, config: CommissioningConfig) -> None:
        self.sign = sign
        self.rated = float(config.rated_current)
        self.h = float(config.period) / SUBSTEPS
        self.windows = windows
        # Normalised command on the fine grid of each window (held over each period).
        self.commands = [np.repeat(np.clip(current[a:b] / self.rated, -1, 1), SUBSTEPS)
                         for a, b in windows]

    def basis(self, w: float, delay: float, lag: float) -> list[np.ndarray]:
        """∫ u_eff dt (A·s) at the rows of each window (0 at its start)."""
        out = []
        a = math.exp(-self.h / max(lag, 1e-6))
        shift = delay / self.h
        whole, frac = int(math.floor(shift)), shift - math.floor(shift)
        edge = min(w / self.rated, 0.999)
        for command in self.commands:
            # y[j] = x(τ_{j+1}) for the command held over [τ_j, τ_{j+1}) (exact lag), so
            # x(τ_j) = X[j] with X = [0, y...]; x(τ_j − D) lies between X[j − whole] and
            # X[j − whole − 1], which are x[j + 1] and x[j] below.
            x = np.concatenate([np.zeros(whole + 2), lfilter([1.0 - a], [1.0, -a], command)])
            n = command.size
            idx = np.arange(n + 1) + 1
            spool = (1.0 - frac) * x[idx] + frac * x[idx - 1]
            u_eff = (self.sign * self.rated / (1.0 - edge)
                     * np.maximum(self.sign * spool - edge, 0.0))
            integral = np.concatenate([[0.0], np.cumsum(0.5 * (u_eff[1:] + u_eff[:-1]))])
            out.append(integral[::SUBSTEPS][:n // SUBSTEPS] * self.h)
        return out


@dataclass
class _Direction:
    """The data of one cylinder in one direction: its windows, the rows the fit uses."""

    name: str
    sign: float
    windows: list
    masks: list          # per window: rows (relative to its start) in the residual
    data: np.ndarray     # the readings at those rows, windows concatenated
    model: _Model
    onsets: list         # A: currents at which a ramp saw motion
    start: tuple         # (w, K) from the speed line: the fit's first guess
    nuisance: np.ndarray  # offset and drift columns (``_nuisance``)

    def basis(self, w: float, delay: float, lag: float) -> list[np.ndarray]:
        return [phi[m] for phi, m in zip(self.model.basis(w, delay, lag), self.masks)]

    def design(self, w: float, delay: float, lag: float) -> np.ndarray:
        """Columns: ∫u_eff dt (for K), then the nuisance (per window offset and drift)."""
        return np.column_stack([np.concatenate(self.basis(w, delay, lag)), self.nuisance])


def _nuisance(times: list[np.ndarray], spacing: float) -> np.ndarray:
    """Block-diagonal nuisance columns: per window, piecewise-linear hat functions of time
    with knots every ``spacing`` s (they sum to one: the window's offset y_0 and a slow
    drift); ``spacing`` <= 0: the offset alone."""
    blocks = []
    for t in times:
        if spacing <= 0 or np.ptp(t) < 1.5 * spacing:
            blocks.append(np.ones((t.size, 1)))
            continue
        knots = np.linspace(t.min(), t.max(), int(round(np.ptp(t) / spacing)) + 1)
        eye = np.eye(knots.size)
        blocks.append(np.column_stack([np.interp(t, knots, eye[j]) for j in range(knots.size)]))
    rows = sum(b.shape[0] for b in blocks)
    out = np.zeros((rows, sum(b.shape[1] for b in blocks)))
    r = c = 0
    for b in blocks:
        out[r:r + b.shape[0], c:c + b.shape[1]] = b
        r, c = r + b.shape[0], c + b.shape[1]
    return out


def _direction(t, current, position, fresh, name, sign, config) -> _Direction | None:
    """The fit rows of one direction (module docstring), or None without enough of them."""
    windows = stimulus_windows(current[:, None], sign)
    n_skip = int(round(FIT_SKIP / config.period))
    n_tail = int(round(FIT_TAIL / config.period))
    masks, onsets, level_rows, kept = [], [], [], []
    for a, b in windows:
        levels = _levels(current, a, b)
        if not levels:
            continue
        mask = np.zeros(b - a, dtype=bool)
        first, last = levels[0][0] + n_skip, levels[-1][1] + n_tail
        mask[max(first - a, 0):min(last - a, b - a)] = True
        mask &= fresh[a:b] & np.isfinite(position[a:b])
        if levels[0][0] > a:            # a ramp came first: where it saw motion
            onsets.append(float(np.max(np.abs(current[a:levels[0][0]]))))
        if mask.sum() >= 4:
            kept.append((a, b))
            masks.append(mask)
            level_rows.extend(levels)
    if sum(int(m.sum()) for m in masks) < 8:
        return None
    data = np.concatenate([position[a:b][m] for (a, b), m in zip(kept, masks)])
    times = [t[a:b][m] for (a, b), m in zip(kept, masks)]
    return _Direction(name, sign, kept, masks, data, _Model(t, current, kept, sign, config),
                      onsets, _speed_line(t, current, position, fresh, level_rows, sign, config),
                      _nuisance(times, DRIFT_KNOTS))


def fit_cylinder(t, current, position, fresh, config, sigma) -> dict:
    """Fit one cylinder: per direction K and w, and one delay D and lag τ for its valve
    (the same spool drive moves it both ways), jointly over both directions. Returns
    ``{direction: figures}`` for the directions with data."""
    groups = [g for g in (_direction(t, current, position, fresh, name, sign, config)
                          for name, sign in (('extend', 1.0), ('retract', -1.0))) if g]
    if not groups:
        return {}
    n = len(groups)
    weights = np.ones(n)

    def projected(p):
        residuals, coefs = [], []
        for j, g in enumerate(groups):
            design = g.design(p[j], p[n], p[n + 1])
            coef, *_ = np.linalg.lstsq(design, g.data, rcond=None)
            residuals.append((g.data - design @ coef) * weights[j])
            coefs.append(coef)
        return np.concatenate(residuals), coefs

    low = [0.0] * n + [0.0, 1e-3]
    high = [config.max_current] * n + [0.2, 0.3]

    def solve(start):
        start = np.clip(start, low, np.array(high) - 1e-6)
        return least_squares(lambda p: projected(p)[0], start, bounds=(low, high),
                             x_scale=[1e-4] * n + [5e-3, 5e-3], diff_step=1e-3)

    best = None
    for delay0 in (0.005, 0.04):
        for lag0 in (0.01, 0.05):
            sol = solve([g.start[0] for g in groups] + [delay0, lag0])
            if best is None or sol.cost < best.cost:
                best = sol
    # Each direction weighted by its own residual deviation (a direction whose motion
    # judders, e.g. lowering on the balance valve, then cannot pull the valve's D and τ).
    spread = _spreads(projected(best.x)[0], groups, weights)
    if n > 1:
        weights = 1.0 / spread
        best = solve(best.x)
        spread = _spreads(projected(best.x)[0], groups, weights)
    residual, coefs = projected(best.x)
    residual = np.concatenate([r / w for r, w in zip(_split(residual, groups), weights)])
    delay, lag = float(best.x[n]), float(best.x[n + 1])
    se = _standard_errors(groups, [float(c[0]) for c in coefs], list(best.x[:n]), delay, lag,
                          [c[1:] for c in coefs], spread)
    adequacy = np.minimum(1.0, (2.0 * sigma / np.maximum(spread, 1e-12)) ** 2)

    def quality(error, tol, a):
        return float(a / (1.0 + (error / tol) ** 2)) if math.isfinite(error) else 0.0

    out = {}
    a_valve = float(adequacy.max())
    q_delay = quality(se['delay'], TOLERANCE['delay'], a_valve)
    q_lag = quality(se['lag'], TOLERANCE['lag'], a_valve)
    for j, (g, r) in enumerate(zip(groups, _split(residual, groups))):
        w = float(best.x[j])
        beyond = 1.0 / (1.0 - min(w / config.rated_current, 0.999))   # per ampere beyond w
        gain = float(coefs[j][0]) * beyond
        q_w = quality(se['dead_zone'][j], TOLERANCE['dead_zone'], adequacy[j])
        if g.onsets and w > min(g.onsets) + 1e-4:
            q_w /= 3.0                    # motion began below the fitted dead zone
        chunks, k = [], 0
        for m in g.masks:
            chunks.append(r[k:k + int(m.sum())])
            k += int(m.sum())
        out[g.name] = {
            'velocity_gain': (gain, quality(se['velocity_gain'][j] * beyond,
                                            TOLERANCE['velocity_gain'] * abs(gain),
                                            adequacy[j])),
            'dead_zone': (w, q_w),
            'delay': (delay, q_delay),
            'lag': (lag, q_lag),
            'onset': (min(g.onsets), 1.0) if g.onsets else (math.nan, 0.0),
            'residual': (float(np.sqrt(np.mean(r ** 2))), float(r.size)),
            'chunks': chunks,
        }
    return out


def _split(residual: np.ndarray, groups) -> list[np.ndarray]:
    """The residual vector cut into the directions' parts."""
    out, k = [], 0
    for g in groups:
        out.append(residual[k:k + g.data.size])
        k += g.data.size
    return out


def _spreads(residual: np.ndarray, groups, weights) -> np.ndarray:
    """Residual deviation (m) of each direction (unweighted), per its degrees of freedom."""
    out = []
    for r, g, w in zip(_split(residual, groups), groups, weights):
        dof = max(r.size - 2 - g.nuisance.shape[1], 1)
        out.append(math.sqrt(float(np.sum((r / w) ** 2)) / dof))
    return np.maximum(np.array(out), 1e-9)


def _speed_line(t, current, position, fresh, level_rows, sign, config):
    """(dead zone A, gain) from a line through the steady speed of each level: the start of
    the nonlinear fit."""
    settle = int(round(0.15 / config.period))
    a_list, v_list = [], []
    for a, b in level_rows:
        rows = np.arange(a + settle, b)
        rows = rows[fresh[rows] & np.isfinite(position[rows])]
        if rows.size >= 3:
            v = np.polyfit(t[rows] - t[rows[0]], position[rows], 1)[0]
            if sign * v > 1e-4:
                a_list.append(abs(current[a]))
                v_list.append(sign * v)
    rated = config.rated_current
    if len(a_list) >= 2 and np.ptp(a_list) > 0:
        slope, intercept = np.polyfit(a_list, v_list, 1)
        if slope > 0:
            w = float(np.clip(-intercept / slope, 0.0, config.max_current))
            return w, float(slope * (1 - w / rated))
    if a_list:
        return max(min(a_list) - 5e-4, 0.0), 8.0
    return 0.0, 8.0


def _standard_errors(groups, gains, widths, delay, lag, offsets, spread) -> dict:
    """Standard errors of every K, w and of D, τ from a finite-difference Jacobian J of the
    full model (all parameters, the nuisance included): cov = (Jᵀ W J)⁻¹ with W the inverse
    residual variance of each direction (``spread``)."""
    n = len(groups)
    params = np.concatenate([gains, widths, [delay, lag]] + list(offsets))

    def predict(p):
        out, k = [], 2 * n + 2
        for j, g in enumerate(groups):
            phi = np.concatenate(g.basis(p[n + j], max(p[2 * n], 0.0), max(p[2 * n + 1], 1e-4)))
            m = g.nuisance.shape[1]
            out.append(p[j] * phi + g.nuisance @ p[k:k + m])
            k += m
        return np.concatenate(out)

    steps = np.concatenate([1e-3 * np.maximum(np.abs(gains), 1e-3), np.full(n, 1e-5),
                            [5e-4, 5e-4], np.full(params.size - 2 * n - 2, 1e-6)])
    base = predict(params)
    jac = np.empty((base.size, params.size))
    for j in range(params.size):
        p = params.copy()
        p[j] += steps[j]
        jac[:, j] = (predict(p) - base) / steps[j]
    weight = np.concatenate([np.full(g.data.size, 1.0 / sd ** 2)
                             for g, sd in zip(groups, spread)])
    try:
        error = np.sqrt(np.clip(np.diag(np.linalg.inv(jac.T @ (jac * weight[:, None]))), 0.0,
                                None))
    except np.linalg.LinAlgError:
        error = np.full(params.size, math.inf)
    return {'velocity_gain': error[:n], 'dead_zone': error[n:2 * n], 'delay': error[2 * n],
            'lag': error[2 * n + 1]}


# --- the hydraulic frequency ----------------------------------------------------------------

def hydraulic_peak(chunks: list[np.ndarray], period: float,
                   segment: int = SEGMENT) -> tuple[float, float] | None:
    """(ω rad/s, quality) of the residual spectrum's peak, or None (module docstring)."""
    window = np.hanning(segment)
    spectra = []
    for chunk in chunks:
        for a in range(0, chunk.size - segment + 1, segment // 2):
            piece = chunk[a:a + segment]
            piece = (piece - np.polyval(np.polyfit(np.arange(segment), piece, 1),
                                        np.arange(segment))) * window
            spectra.append(np.abs(np.fft.rfft(piece)) ** 2)
    if len(spectra) < 4:
        return None
    psd = np.mean(spectra, axis=0)
    freq = np.fft.rfftfreq(segment, period)
    band = (freq >= 3.0) & (freq <= 0.45 / period)
    if band.sum() < 5:
        return None
    k = np.flatnonzero(band)[np.argmax(psd[band])]
    ratio = psd[k] / np.median(psd[band])
    if ratio < 8.0:
        return None
    # Parabolic interpolation of the peak between bins.
    f = freq[k]
    if 0 < k < psd.size - 1:
        a, b, c = np.log(psd[k - 1:k + 2])
        denom = a - 2 * b + c
        if denom < 0:
            f += 0.5 * (a - c) / denom * (freq[1] - freq[0])
    return 2 * math.pi * float(f), float(min(1.0, (ratio - 8.0) / 24.0 + 0.25))
