"""Commissioning: identify the plant from a bounded excitation, derive the gains, write them.

While the lift holds (segment on or off), :class:`CommissioningPlan` drives both valves open
loop with a bounded stimulus (|i| ≤ ``max_current``, each cylinder within ±``max_travel`` of
its start, ended by any interlock, stop or estop of the caller) and :func:`analyse` identifies
from the record, per cylinder and direction, the velocity gain, dead zone, delay and lag (and
the hydraulic frequency where the data shows it), and the sensor's own sample period and
noise, each with a quality 0..1. :func:`design_gains` derives every node's parameters from
that model by a documented rule (``design.py``) and :func:`overlay` makes the params file the
nodes load with ``--params-file``. The whole run takes 20–28 s of machine time (bound
``CommissioningPlan.duration_bound`` = 54 s < 60 s).

* ``plan.py``     the stimulus (quiet hold, ramps to motion onset, speed levels, return);
* ``analysis.py`` the sensor figures and the valve-cylinder model fit (dead zone, gain,
                  delay, lag), their qualities, the hydraulic frequency;
* ``design.py``   the design rule and the params overlay.

Typical use (``core/stages/commissioning_run.py`` does this inside the lift supervisor)::

    plan = CommissioningPlan(CommissioningConfig(), start_position)
    while (current := plan.stimulus(t, raw_reading)) is not None:
        ...                                  # apply current for one period, record t, current, reading
    result = analyse(t, currents, readings, plan.config)
    gains = design_gains(result, plan.config.period)
    yaml.safe_dump(overlay(result, gains))
"""
from .analysis import CommissioningResult, analyse
from .design import design_gains, overlay
from .plan import CommissioningConfig, CommissioningPlan

__all__ = ['CommissioningConfig', 'CommissioningPlan', 'CommissioningResult', 'analyse',
           'design_gains', 'overlay']
