"""How an analysed lift run is judged: its worst-case figures and whether it diverged.

The one rule the tuning cost (``segment-lift tune``), the comparison report (``segment-lift
compare``) and the robustness sweep (``segment-lift sweep``) share, so the three agree on
every run. Input: a run's analysis result (``analyze.analyze_run`` or
``tools.batch.batch_metrics``: ``summary`` = worst case over motions of
:func:`core.metrics.summarize`, ``motions`` = the per-motion list), SI units (m, s).

**Divergence.** A run has diverged when a peak tracking error ``max |e|`` exceeds
:data:`DIVERGED_ERROR` (30 mm) or the synchronisation error ``max |y_L − y_R|`` exceeds
:data:`DIVERGED_SYNC` (10 mm) — the limits at which the lift manager FAULTs
(``tracking_fault_limit``, ``sync_fault_limit``) — *or when either figure is not a finite
number*. A NaN (or missing, or infinite) peak or sync means the displacement itself became
NaN or infinite (a simulation that blew up) or that the run has no figure at all (no motion,
a run cut short before it moved): a run that cannot show it stayed within the limits counts
as diverged, in every tool alike.

**Worst case** (:func:`worst_case`, per cylinder, the substitutions of the tuning cost): a
cylinder that never settles within its motion (e_ss undefined) counts its peak error as its
e_ss (``unsettled``) and the longest motion's length as its settling time; a missing final
error (no hold) counts the peak error; a run without motions has infinite peak and sync.
"""
from __future__ import annotations

import math
import numbers
from typing import Any, Iterable

DIVERGED_ERROR = 0.030      # m, peak |e| beyond which a run counts as diverged
DIVERGED_SYNC = 0.010       # m, |y_L − y_R| beyond which a run counts as diverged


def is_number(value: Any) -> bool:
    """True for a finite int or float (None, NaN and ±inf are not numbers here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool) \
        and math.isfinite(value)


def diverged(peak: Iterable[Any] | Any, sync_max: Any) -> bool:
    """Whether figures ``peak`` (per cylinder, or one value; m) and ``sync_max`` (m) mean a
    diverged run: a value beyond its limit, or any value not a finite number (see the
    module docstring)."""
    peaks = [peak] if peak is None or isinstance(peak, numbers.Real) else list(peak)
    if not peaks or not all(is_number(p) for p in peaks) or not is_number(sync_max):
        return True
    return max(peaks) > DIVERGED_ERROR or sync_max > DIVERGED_SYNC


def worst_case(result: dict[str, Any]) -> dict[str, Any]:
    """Per-cylinder figures of one analysed run with the substitutions of the module
    docstring (SI units): ``e_ss``, ``settling``, ``final``, ``peak`` (lists [L, R]),
    ``sync``, ``unsettled`` (a cylinder never settled), ``diverged`` (:func:`diverged`) and
    ``motions`` (their number)."""
    summary = result['summary']
    motions = result.get('motions') or []
    if not motions:
        inf2 = [math.inf, math.inf]
        return {'e_ss': list(inf2), 'settling': list(inf2), 'final': list(inf2),
                'peak': list(inf2), 'sync': math.inf, 'unsettled': True, 'diverged': True,
                'motions': 0}
    peak = [_float(v) for v in summary['peak_error']]
    length = max(m['t_end'] - m['t_start'] for m in motions)
    e_ss = [_or(summary['steady_state_error'][j], peak[j]) for j in range(2)]
    settling = [_or(summary['settling_time'][j], length) for j in range(2)]
    final = [_or(summary['final_error'][j], peak[j]) for j in range(2)]
    unsettled = not all(is_number(v) for v in summary['steady_state_error'])
    sync = _float(summary['sync_max'])
    return {'e_ss': e_ss, 'settling': settling, 'final': final, 'peak': peak, 'sync': sync,
            'unsettled': unsettled, 'diverged': diverged(peak, sync), 'motions': len(motions)}


def _float(value: Any) -> float:
    """``value`` as a float; None (JSON null) -> NaN."""
    return math.nan if value is None else float(value)


def _or(value: Any, substitute: float) -> float:
    return value if is_number(value) else substitute
