"""Re-export of :mod:`segment_lift_ros.bagio.runs` for the importers outside the bag tools
that still name this module (tools/batch.py, test/test_suite_lockstep.py). New code imports
:mod:`segment_lift_ros.bagio`; this module goes once those two do."""
from segment_lift_ros.bagio.runs import BagDataError, RunData, load_run

__all__ = ['BagDataError', 'RunData', 'load_run']
