"""The stamp joiner of the controllers and the synchroniser: one computation per stamp once
every input is in, a resent driving input answered from the cache, bounded memory."""
from __future__ import annotations

from segment_lift_ros.core.stages.joiner import StampJoiner
from segment_lift_ros.core.stages.stamps import StampWindow

MS = 1_000_000
P = 10 * MS


def _joiner(depth: int = 4):
    computed, published = [], []

    def compute(stamp, inputs):
        computed.append((stamp, dict(inputs)))
        return ('out', stamp)

    joiner = StampJoiner(('filtered', 'reference'), compute, published.append,
                         StampWindow(period=0.01), clock=lambda: None, depth=depth)
    return joiner, computed, published


def test_a_stamp_is_computed_once_when_every_input_is_in_whatever_their_order():
    joiner, computed, published = _joiner()
    joiner.add('filtered', 0, 'f0')
    assert computed == []                              # the reference is still missing
    joiner.add('reference', 0, 'r0')
    joiner.add('reference', P, 'r1')                   # the other order for the next stamp
    joiner.add('filtered', P, 'f1')
    assert computed == [(0, {'filtered': 'f0', 'reference': 'r0'}),
                        (P, {'filtered': 'f1', 'reference': 'r1'})]
    assert published == [('out', 0), ('out', P)]


def test_a_resent_driving_input_is_answered_from_the_cache_and_not_computed_again():
    joiner, computed, published = _joiner()
    for k in range(3):
        joiner.add('filtered', k * P, f'f{k}')
        joiner.add('reference', k * P, f'r{k}')
    joiner.add('filtered', P, 'f1 again')              # the plant's resend of step 1
    joiner.add('reference', P, 'r1 again')             # a non-driving repeat: nothing
    assert len(computed) == 3
    assert published == [('out', 0), ('out', P), ('out', 2 * P), ('out', P)]


def test_the_cache_and_the_pending_slots_stay_bounded_over_a_long_run():
    joiner, computed, published = _joiner(depth=4)
    for k in range(200):
        joiner.add('filtered', k * P, k)
        joiner.add('reference', k * P, k)
        joiner.add('filtered', (k + 1) * P, k + 1)     # the next step's first input, early
        assert len(joiner._done) <= 5 and len(joiner._pending) <= 1
    assert len(computed) == 200
    # the newest depth + 1 steps are still answered from the cache, older ones are not
    before = len(published)
    joiner.add('filtered', 199 * P, 'resend')
    joiner.add('filtered', 195 * P, 'resend')
    assert published[before:] == [('out', 199 * P), ('out', 195 * P)]
    joiner.add('filtered', 190 * P, 'too old')         # gone from the cache, behind the gate
    assert len(published) == before + 2 and len(computed) == 200


def test_a_slot_overtaken_by_a_later_step_is_dropped_not_computed():
    joiner, computed, _ = _joiner()
    joiner.add('filtered', 0, 'f0')                    # step 0 never gets its reference
    joiner.add('filtered', P, 'f1')
    joiner.add('reference', P, 'r1')                   # step 1 completes first
    joiner.add('reference', 0, 'r0 late')              # step 0's slot is gone
    assert [stamp for stamp, _ in computed] == [P]
    assert joiner._pending == {}
