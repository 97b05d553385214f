"""Tracking and synchronisation metrics of a lift run (docs/design.md §6), numpy only.

Every function takes arrays on one common timeline: ``t`` (N,) in seconds (strictly
increasing), per-cylinder arrays (N, 2) in joint order (left, right), SI units (m, m/s, A).
The bag reader (``bagio/runs.py``) builds that timeline by joining topics on equal header
stamps; this module knows nothing of bags or ROS.

Definitions (version :data:`METRICS_VERSION`; the same text is in :data:`DEFINITIONS` and in
the JSON output of ``segment-lift analyze``):

* **tracking error** ``e = r − y`` per cylinder (m), ``r`` the reference position and ``y``
  the displacement signal chosen for the analysis (ground truth, raw or filtered).
* **moving**: sample k is moving when the reference is enabled and
  ``|ṙ_k| > eps`` on either cylinder (``eps`` default 1e-6 m/s).
* **motion**: starts at the first moving sample after a non-moving one (or at sample 0 if it
  moves); ends (exclusive) at the start of the next motion, at the first disabled-reference
  sample, or at the end of the data — so the hold after a move belongs to it. Samples
  before the first motion belong to no motion. Within a motion the reference moves on
  ``[start, stop)`` and holds on ``[stop, end)``; ``stop == end`` means it never held.
* **settling time** (per cylinder): ``t[k_s] − t[start]`` with ``k_s`` the first sample of
  the motion from which ``|e| ≤ band`` (default 2 mm) holds on every remaining sample of
  the motion. 0 when it holds from the start; NaN when the last sample is outside the band
  (never settles).
* **steady-state error** ``e_ss`` (per cylinder): ``max |e|`` over samples ``k_s ≤ k ≤ k_m``,
  ``k_m = min(stop, end − 1)`` (the sample at which the reference reaches its target is
  included). NaN when the cylinder never settles or settles only after ``k_m`` (no steady
  state during the movement).
* **peak error**, **RMS error** (per cylinder): ``max |e|`` and ``sqrt(mean e²)`` over the
  whole motion ``[start, end)``.
* **synchronisation error**: ``δ = y_L − y_R`` (the raw difference); ``sync_max = max |δ|``
  and ``sync_rms = sqrt(mean δ²)`` over ``[start, end)``. The relative synchronisation
  error ``δ_rel = (y_L − y_R) − (r_L − r_R)`` with ``sync_rel_max``, ``sync_rel_rms`` alike
  (equal to the raw ones when the reference keeps both cylinders level).
* **final positioning error** (per cylinder): ``mean |r_end − y_k|`` with ``r_end = r[end−1]``
  over the hold samples ``k ∈ [stop, end)`` with ``t_k ≥ t[end−1] − final_window`` (default
  0.5 s, 1 ns tolerance). NaN when the motion has no hold.
* **valve saturation time** (per cylinder): zero-order hold,
  ``Σ (t_{k+1} − t_k)`` over samples k (all but the last of the window) with
  ``|u_k| ≥ 0.999 · rated`` (rated 0.04 A). NaN currents count as not saturated.
* **command latency**: ``log_time − header.stamp`` of each ``valve_command`` (s); median,
  99th percentile and max. Meaningful in real time only (in lockstep, log time is wall time
  and the stamp is sim time).
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, field

import numpy as np

METRICS_VERSION = '1'

DEFAULT_BAND = 0.002          # m, settling band
DEFAULT_FINAL_WINDOW = 0.5    # s, averaging window of the final positioning error
DEFAULT_MOVE_EPS = 1e-6       # m/s, |r_dot| above which the reference is moving
RATED_CURRENT = 0.04          # A, valve rated current
SATURATION_FRACTION = 0.999   # |u| >= fraction * rated counts as saturated
_TIME_TOL = 1e-9              # s, tolerance on window boundaries (1 ns stamp resolution)

DEFINITIONS: dict[str, str] = {
    'tracking_error': 'e = r - y per cylinder (m)',
    'moving': 'reference enabled and |r_dot| > eps on either cylinder',
    'motion': ('from the first moving sample after a non-moving one to (exclusive) the next '
               'motion start, the first disabled-reference sample or the data end; the '
               'reference moves on [start, stop) and holds on [stop, end)'),
    'settling_time': ('t[k_s] - t[start], k_s the first sample from which |e| <= band for '
                      'the rest of the motion; 0 if from the start; NaN (null) if the last '
                      'sample is outside the band'),
    'steady_state_error': ('max |e| over k_s <= k <= min(stop, end-1); NaN (null) if never '
                           'settled or settled only after the reference stopped'),
    'peak_error': 'max |e| over the motion',
    'rms_error': 'sqrt(mean e^2) over the motion',
    'sync_max': 'max |y_L - y_R| over the motion',
    'sync_rms': 'sqrt(mean (y_L - y_R)^2) over the motion',
    'sync_rel_max': 'max |(y_L - y_R) - (r_L - r_R)| over the motion',
    'sync_rel_rms': 'sqrt(mean ((y_L - y_R) - (r_L - r_R))^2) over the motion',
    'final_error': ('mean |r[end-1] - y_k| over hold samples with t_k >= t[end-1] - '
                    'final_window; NaN (null) without a hold'),
    'valve_saturation_time': ('zero-order hold: sum of (t_{k+1} - t_k) over samples with '
                              '|u_k| >= 0.999 * rated current'),
    'command_latency': 'valve_command log time - header stamp (s): median, p99, max',
}


@dataclass(frozen=True)
class Motion:
    """Index range of one motion on the common timeline (see the module docstring).

    ``start`` first moving sample, ``stop`` first hold sample (``== end`` without a hold),
    ``end`` exclusive end. ``start <= stop <= end``.
    """

    start: int
    stop: int
    end: int

    @property
    def has_hold(self) -> bool:
        return self.stop < self.end

    def __len__(self) -> int:
        return self.end - self.start


@dataclass
class MotionMetrics:
    """Metrics of one motion; per-cylinder values are arrays (2,) [left, right], SI units."""

    t_start: float                 # s, time of the first moving sample
    t_stop: float                  # s, time of the first hold sample (NaN without a hold)
    t_end: float                   # s, time of the last sample of the motion
    samples: int
    r_start: np.ndarray            # m, reference at the motion start
    r_end: np.ndarray              # m, reference at the last sample (the hold target)
    settling_time: np.ndarray      # s
    steady_state_error: np.ndarray  # m
    peak_error: np.ndarray         # m
    rms_error: np.ndarray          # m
    final_error: np.ndarray        # m
    sync_max: float                # m
    sync_rms: float                # m
    sync_rel_max: float            # m
    sync_rel_rms: float            # m
    valve_saturation_time: np.ndarray = field(
        default_factory=lambda: np.full(2, np.nan))  # s, NaN when no valve data

    def to_dict(self) -> dict:
        """Plain-Python dict (lists for arrays, NaN kept as float NaN)."""
        out = asdict(self)
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in out.items()}


# --- elementary quantities --------------------------------------------------------------

def tracking_error(r: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``e = r − y`` (m), same shape as the inputs."""
    return np.asarray(r, dtype=float) - np.asarray(y, dtype=float)


def sync_error(y: np.ndarray) -> np.ndarray:
    """Raw synchronisation error ``δ = y_L − y_R`` (m), shape (N,)."""
    y = np.asarray(y, dtype=float)
    return y[:, 0] - y[:, 1]


def relative_sync_error(y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Synchronisation error relative to the reference, ``(y_L − y_R) − (r_L − r_R)`` (m)."""
    r = np.asarray(r, dtype=float)
    return sync_error(y) - (r[:, 0] - r[:, 1])


def moving_mask(r_dot: np.ndarray, enabled: np.ndarray | None = None,
                eps: float = DEFAULT_MOVE_EPS) -> np.ndarray:
    """Boolean (N,): reference enabled and ``|ṙ| > eps`` (m/s) on either cylinder."""
    r_dot = np.asarray(r_dot, dtype=float)
    with np.errstate(invalid='ignore'):
        moving = np.any(np.abs(r_dot) > eps, axis=1)
    if enabled is not None:
        moving &= np.asarray(enabled, dtype=bool)
    return moving


def segment_motions(r_dot: np.ndarray, enabled: np.ndarray | None = None,
                    eps: float = DEFAULT_MOVE_EPS) -> list[Motion]:
    """Split the timeline into motions (module docstring): a list of :class:`Motion`."""
    r_dot = np.asarray(r_dot, dtype=float)
    n = r_dot.shape[0]
    if n == 0:
        return []
    enabled = np.ones(n, bool) if enabled is None else np.asarray(enabled, dtype=bool)
    moving = moving_mask(r_dot, enabled, eps)
    starts = np.flatnonzero(moving & ~np.concatenate(([False], moving[:-1])))
    disabled = np.flatnonzero(~enabled)
    motions = []
    for i, start in enumerate(starts):
        end = int(starts[i + 1]) if i + 1 < len(starts) else n
        after = disabled[disabled > start]
        if after.size and after[0] < end:
            end = int(after[0])
        still = np.flatnonzero(~moving[start:end])
        stop = int(start + still[0]) if still.size else end
        motions.append(Motion(int(start), stop, end))
    return motions


def settling_index(abs_error: np.ndarray, band: float = DEFAULT_BAND) -> int | None:
    """First index k of a 1-D ``|e|`` array with ``|e[j]| ≤ band`` for all j ≥ k.

    None when the last sample is outside the band (never settles) or the array is empty.
    NaN samples count as outside the band.
    """
    abs_error = np.asarray(abs_error, dtype=float)
    if abs_error.size == 0:
        return None
    with np.errstate(invalid='ignore'):
        outside = np.flatnonzero(~(abs_error <= band))
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return None if last == abs_error.size - 1 else last + 1


def valve_saturation_time(t: np.ndarray, u: np.ndarray, rated: float = RATED_CURRENT,
                          fraction: float = SATURATION_FRACTION) -> np.ndarray:
    """Time (s) each cylinder's valve current spent at ``|u| ≥ fraction·rated``, shape (2,).

    Zero-order hold: sample k counts ``t[k+1] − t[k]``; the last sample counts nothing.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float).reshape(len(t), -1)
    if len(t) < 2:
        return np.zeros(u.shape[1])
    dt = np.diff(t)
    with np.errstate(invalid='ignore'):
        saturated = np.abs(u[:-1]) >= fraction * rated
    return (saturated * dt[:, None]).sum(axis=0)


def latency_stats(log_ns: np.ndarray, stamp_ns: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile and max of ``log − stamp`` (s) plus the sample count."""
    d = (np.asarray(log_ns, dtype=np.int64) - np.asarray(stamp_ns, dtype=np.int64)) * 1e-9
    if d.size == 0:
        return {'median': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'count': 0}
    return {'median': float(np.median(d)), 'p99': float(np.percentile(d, 99)),
            'max': float(np.max(d)), 'count': int(d.size)}


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


# --- one motion ---------------------------------------------------------------------------

def motion_metrics(t: np.ndarray, r: np.ndarray, y: np.ndarray, motion: Motion, *,
                   u: np.ndarray | None = None, band: float = DEFAULT_BAND,
                   final_window: float = DEFAULT_FINAL_WINDOW,
                   rated: float = RATED_CURRENT) -> MotionMetrics:
    """All metrics of one motion (definitions in the module docstring).

    ``t`` (N,) s, ``r``/``y``/``u`` (N, 2) on the same timeline; ``motion`` indexes them.
    An empty motion gives NaN everywhere (``samples == 0``).
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    y = np.asarray(y, dtype=float)
    s, m, n = motion.start, motion.stop, motion.end
    if not 0 <= s <= m <= n <= len(t):
        raise ValueError(f'motion {motion} out of range for {len(t)} samples')
    nan2 = np.full(2, np.nan)
    if n == s:
        return MotionMetrics(np.nan, np.nan, np.nan, 0, nan2.copy(), nan2.copy(),
                             nan2.copy(), nan2.copy(), nan2.copy(), nan2.copy(), nan2.copy(),
                             np.nan, np.nan, np.nan, np.nan, nan2.copy())
    tm, rm, ym = t[s:n], r[s:n], y[s:n]
    e = tracking_error(rm, ym)
    abs_e = np.abs(e)
    k_move = min(m, n - 1) - s          # last movement sample, relative to s
    settling = nan2.copy()
    e_ss = nan2.copy()
    for j in range(2):
        k_s = settling_index(abs_e[:, j], band)
        if k_s is None:
            continue
        settling[j] = tm[k_s] - tm[0]
        if k_s <= k_move:
            e_ss[j] = np.max(abs_e[k_s:k_move + 1, j])
    r_end = rm[-1].copy()
    final = nan2.copy()
    if motion.has_hold:
        hold_t, hold_y = t[m:n], y[m:n]
        window = hold_t >= tm[-1] - final_window - _TIME_TOL
        final = np.mean(np.abs(r_end - hold_y[window]), axis=0)
    delta = sync_error(ym)
    delta_rel = relative_sync_error(ym, rm)
    sat = nan2.copy() if u is None else valve_saturation_time(
        tm, np.asarray(u, dtype=float)[s:n], rated)
    return MotionMetrics(
        t_start=float(tm[0]), t_stop=float(t[m]) if motion.has_hold else float('nan'),
        t_end=float(tm[-1]), samples=int(n - s), r_start=rm[0].copy(), r_end=r_end,
        settling_time=settling, steady_state_error=e_ss, peak_error=np.max(abs_e, axis=0),
        rms_error=_rms(e), final_error=final,
        sync_max=float(np.max(np.abs(delta))), sync_rms=float(_rms(delta)),
        sync_rel_max=float(np.max(np.abs(delta_rel))), sync_rel_rms=float(_rms(delta_rel)),
        valve_saturation_time=sat)


def run_metrics(t: np.ndarray, r: np.ndarray, r_dot: np.ndarray, y: np.ndarray, *,
                enabled: np.ndarray | None = None, u: np.ndarray | None = None,
                band: float = DEFAULT_BAND, final_window: float = DEFAULT_FINAL_WINDOW,
                eps: float = DEFAULT_MOVE_EPS,
                rated: float = RATED_CURRENT) -> list[MotionMetrics]:
    """Segment a run into motions and compute :func:`motion_metrics` for each."""
    return [motion_metrics(t, r, y, mo, u=u, band=band, final_window=final_window,
                           rated=rated)
            for mo in segment_motions(r_dot, enabled, eps)]


def summarize(motions: list[MotionMetrics]) -> dict:
    """Worst case over motions: NaN-ignoring max of each metric (NaN if none is finite).
    Per-cylinder metrics are [L, R] lists also without any motion ([NaN, NaN]).

    ``unsettled`` counts (motion, cylinder) pairs whose settling time is NaN.
    """
    per_cylinder = ('steady_state_error', 'settling_time', 'peak_error', 'rms_error',
                    'final_error', 'valve_saturation_time')

    def worst(values: list, key: str) -> list | float:
        arr = np.asarray(values, dtype=float)
        if arr.size == 0 and key in per_cylinder:
            return [float('nan'), float('nan')]
        if arr.size == 0 or np.all(np.isnan(arr)):
            return np.full(arr.shape[1:], np.nan).tolist() if arr.ndim > 1 else float('nan')
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)   # all-NaN column -> NaN
            out = np.nanmax(arr, axis=0)
        return out.tolist() if isinstance(out, np.ndarray) else float(out)

    keys = ('steady_state_error', 'settling_time', 'peak_error', 'rms_error', 'final_error',
            'sync_max', 'sync_rms', 'sync_rel_max', 'sync_rel_rms', 'valve_saturation_time')
    out = {k: worst([getattr(mo, k) for mo in motions], k) for k in keys}
    out['motions'] = len(motions)
    out['unsettled'] = int(sum(np.isnan(mo.settling_time).sum() for mo in motions))
    return out
