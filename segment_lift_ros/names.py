"""Every name of the topic and service contract, as plain data (no rclpy import).

The one place topic, service and joint names and the QoS choices live (docs/contract.md).
``contract.py`` builds rclpy QoS profiles and messages from these; the ROS-free core, the
bag readers and the offline tools import them directly. Topic names are relative to the
node namespace (default ``/lift``) unless they start with ``/``.
"""
from __future__ import annotations

from dataclasses import dataclass

DEFAULT_NAMESPACE = '/lift'

# Joint order is always (left, right) in every multi-joint message and every array.
JOINT_NAMES: tuple[str, str] = ('left_cylinder', 'right_cylinder')
SIDES: tuple[str, str] = ('left', 'right')
MODEL_FIELDS: tuple[str, ...] = ('a1', 'a2', 'a3', 'b1', 'd')
# The largest joint count any contract message may carry (checked before any other work).
MAX_JOINTS = 8
PRESSURE_JOINTS: tuple[str, ...] = ('left_cylinder_cap', 'left_cylinder_rod',
                                    'right_cylinder_cap', 'right_cylinder_rod')

# --- topics: the loop ------------------------------------------------------------------
PLANT_DISPLACEMENT = 'plant/displacement'      # sensor_msgs/JointState, raw position (m)
FILTERED_DISPLACEMENT = 'filtered/displacement'  # JointState, filtered position, velocity
REFERENCE = 'reference'                        # trajectory_msgs/JointTrajectory, one point
VALVE_COMMAND = 'valve_command'                # JointState, effort = valve current (A)
CLOCK = '/clock'                               # rosgraph_msgs/Clock (lockstep)

# --- topics: the orchestrator's side -----------------------------------------------------
COMMAND = 'command'                            # JointTrajectory, goals
STATE = 'state'                                # JointState, filtered position/velocity
STATUS = 'status'                              # diagnostic_msgs/DiagnosticArray, latched
IN_POSITION = 'in_position'                    # std_msgs/Bool, latched

# --- topics: simulation outputs and diagnostics (documented additions) -------------------
PLANT_TRUE_DISPLACEMENT = 'plant/true_displacement'  # JointState, ground truth
PLANT_PRESSURES = 'plant/pressures'            # JointState, cap/rod pressures (Pa)
FILTER_STATUS = 'filter/status'                # DiagnosticArray, latched
IDENTIFICATION_STATUS = 'identification/status'  # DiagnosticArray, latched
SYNCHRONISER_STATUS = 'synchroniser/status'    # DiagnosticArray, latched
RECORDER_PROGRESS = 'recorder/progress'        # std_msgs/Header, latched
ORCHESTRATOR_PROGRESS = 'orchestrator/progress'  # std_msgs/Header, latched (lockstep lease)
IDENTIFIER_PROGRESS = 'identification/progress'  # std_msgs/Header, latched
PROGRESS_READY = 'ready'          # frame_id of a pace observer's first progress message
PLANT_STATUS = 'plant/status'                  # DiagnosticArray, latched (real time)
LOOP_TIMING = 'loop_timing'                    # DiagnosticArray, latched (tools/loop_timing)
LINK_STATUS = 'link_status'                    # DiagnosticArray, latched (tools/link_watch)

# Recorded besides the namespace's topics.
GLOBAL_RECORDED_TOPICS: tuple[str, ...] = (CLOCK, '/rosout', '/parameter_events')


def model_topic(side: str) -> str:
    """``<side>/model``: identifier -> smc_controller, Float64MultiArray [a1, a2, a3, b1, d]."""
    return f'{check_side(side)}/model'


def effort_topic(side: str) -> str:
    """``<side>/control_effort``: smc_controller -> synchroniser, valve-current demand (A)."""
    return f'{check_side(side)}/control_effort'


def check_side(side: str) -> str:
    """``side`` if it is 'left' or 'right', else ValueError."""
    if side not in SIDES:
        raise ValueError(f'side must be one of {SIDES}, got {side!r}')
    return side


def side_index(side: str) -> int:
    return SIDES.index(check_side(side))


def topic_name(namespace: str, topic: str) -> str:
    """Absolute name of ``topic`` in ``namespace`` ('/lift', 'plant/displacement' ->
    '/lift/plant/displacement'); an absolute topic stays as it is."""
    if topic.startswith('/'):
        return topic
    return f'{namespace.rstrip("/")}/{topic}' if namespace.strip('/') else f'/{topic}'


# Published at every step of a lockstep loop, by publishers that exist from the nodes' start
# (a recorder paced for lockstep waits for all of them before its first progress message).
LOOP_STEP_TOPICS: tuple[str, ...] = (
    PLANT_DISPLACEMENT, PLANT_TRUE_DISPLACEMENT, PLANT_PRESSURES, FILTERED_DISPLACEMENT,
    REFERENCE, *(effort_topic(side) for side in SIDES), VALVE_COMMAND, STATE, CLOCK)


# --- services ----------------------------------------------------------------------------
SRV_ENABLE = 'enable'          # std_srvs/SetBool
SRV_STOP = 'stop'              # std_srvs/Trigger, controlled stop and hold
SRV_ESTOP = 'estop'            # std_srvs/Trigger, valves to zero, latched
SRV_RESET = 'reset'            # std_srvs/Trigger
SRV_COMMISSION = 'commission'  # std_srvs/Trigger, identify the plant from a hold, adopt it
SRV_PLANT_START = 'plant/start'  # std_srvs/Trigger, releases a paused lockstep plant
SRV_LOOP_TIMING_RESET = 'loop_timing/reset'  # std_srvs/Trigger, restarts the loop_timing counts


# --- message size bounds (bytes of CDR), checked before a message is deserialized ---------
# A loop message holds two joints (about 120 bytes); a command at most 1000 points. Larger
# messages are refused unread, so a flood of huge messages costs a length check each.
MAX_LOOP_MESSAGE_BYTES = 2048
MAX_COMMAND_BYTES = 131072


# --- QoS as data ---------------------------------------------------------------------------
@dataclass(frozen=True)
class QosSpec:
    """A QoS choice: history depth, reliable or best effort, transient-local or volatile."""

    depth: int
    reliable: bool = True
    transient_local: bool = False


LOOP_QOS = QosSpec(depth=10)                            # every loop topic
LATCHED_QOS = QosSpec(depth=1, transient_local=True)    # status, in_position, models
CLOCK_QOS = QosSpec(depth=10)
