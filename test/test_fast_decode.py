"""The fast CDR decoders give the deserializer's message, or leave the bytes to it."""
import array
import math
import random

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from segment_lift_ros import contract, fast_decode, fast_messages

SPECIALS = (0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.7976931348623157e308)


def _doubles(rng: random.Random, count: int) -> list[float]:
    return [rng.choice(SPECIALS) if rng.random() < 0.2 else rng.uniform(-1e4, 1e4)
            for _ in range(count)]


def _name(rng: random.Random) -> str:
    return ''.join(rng.choice('abcdefgh_XYZ019') for _ in range(rng.randint(0, 17)))


def _stamp(rng: random.Random, msg) -> None:
    msg.header.stamp.sec = rng.choice((0, 1, 2**31 - 1, -1, -2**31, rng.randint(0, 10**6)))
    msg.header.stamp.nanosec = rng.choice((0, 999_999_999, rng.randint(0, 999_999_999)))
    msg.header.frame_id = _name(rng)


def random_joint_state(rng: random.Random) -> JointState:
    msg = JointState()
    _stamp(rng, msg)
    joints = rng.randint(0, 5)
    msg.name = [_name(rng) for _ in range(joints)]
    for field in ('position', 'velocity', 'effort'):
        setattr(msg, field, _doubles(rng, rng.choice((0, joints, rng.randint(0, 7)))))
    return msg


def random_trajectory(rng: random.Random) -> JointTrajectory:
    msg = JointTrajectory()
    _stamp(rng, msg)
    msg.joint_names = [_name(rng) for _ in range(rng.randint(0, 4))]
    for _ in range(rng.randint(0, 4)):
        point = JointTrajectoryPoint()
        for field in ('positions', 'velocities', 'accelerations', 'effort'):
            setattr(point, field, _doubles(rng, rng.randint(0, 3)))
        point.time_from_start.sec = rng.choice((0, 3, -7, 2**31 - 1))
        point.time_from_start.nanosec = rng.choice((0, 5, 999_999_999))
        msg.points.append(point)
    return msg


KINDS = [(JointState, random_joint_state), (JointTrajectory, random_trajectory)]


def fields(msg):
    """A message as nested tuples of its field values, float64 sequences as their bytes (a
    NaN equals itself, -0.0 differs from 0.0). Serialized bytes cannot be compared: the
    serializer leaves its padding bytes uninitialised."""
    if isinstance(msg, array.array):
        return msg.typecode, msg.tobytes()
    if isinstance(msg, list):
        return tuple(fields(item) for item in msg)
    if hasattr(msg, 'get_fields_and_field_types'):
        return type(msg).__name__, tuple(fields(getattr(msg, name))
                                         for name in msg.get_fields_and_field_types())
    return msg


def _outcome(data: bytes, msg_type):
    """The deserializer's message (``fields``), or the exception type it raised."""
    try:
        return fields(deserialize_message(data, msg_type))
    except Exception as err:  # noqa: BLE001 - what it raises is what is compared
        return type(err)


def test_the_decoders_are_in_use_here():
    assert fast_messages.FAST, 'field checks are on: the decoders are not used'
    assert fast_decode.decoder_for(JointState) is fast_decode.joint_state
    assert fast_decode.decoder_for(JointTrajectory) is fast_decode.joint_trajectory
    assert fast_decode.decoder_for(Float64MultiArray) is None


@pytest.mark.parametrize('msg_type, make', KINDS)
def test_random_messages_decode_to_the_same_bytes_as_the_deserializer(msg_type, make):
    rng = random.Random(11)
    decode = fast_decode.decoder_for(msg_type)
    for _ in range(400):
        data = serialize_message(make(rng))
        fast = decode(data)
        assert fast is not None, data.hex()
        assert type(fast) is msg_type
        assert fields(fast) == _outcome(data, msg_type)


def test_the_loop_messages_decode_equal_and_keep_their_arrays():
    measurement = contract.make_joint_state(12_345_678_901, [0.1, 0.2], [0.01, -0.02], [1e5, 2e5])
    reference = contract.make_reference(12_345_678_901, [0.1, 0.2], [0.01, 0.02], [0.0, 0.0],
                                        effort=[0.5, -0.5])
    for msg, decode in ((measurement, fast_decode.joint_state),
                        (reference, fast_decode.joint_trajectory)):
        decoded = decode(serialize_message(msg))
        assert decoded == msg == deserialize_message(serialize_message(msg), type(msg))
    decoded = fast_decode.joint_state(serialize_message(measurement))
    assert isinstance(decoded.position, array.array) and decoded.position.typecode == 'd'
    assert contract.read_joint_state(decoded).stamp_ns == 12_345_678_901


@pytest.mark.parametrize('msg_type, make', KINDS)
def test_damaged_bytes_are_decoded_as_the_deserializer_decodes_them_or_left_to_it(msg_type,
                                                                                   make):
    """Truncated, flipped and lengthened bytes: whatever the fast decoder returns is what the
    deserializer makes of the same bytes; where it returns None the deserializer decides."""
    rng = random.Random(5)
    decode = fast_decode.decoder_for(msg_type)
    read = left = 0
    for _ in range(120):
        good = serialize_message(make(rng))
        variants = [good[:cut] for cut in range(0, len(good), max(1, len(good) // 12))]
        for _ in range(12):
            damaged = bytearray(good)
            damaged[rng.randrange(len(damaged))] = rng.randrange(256)
            variants.append(bytes(damaged))
        variants.append(good + bytes(rng.randrange(256) for _ in range(9)))
        for data in variants:
            fast = decode(data)
            if fast is None:
                left += 1
                continue
            read += 1
            assert fields(fast) == _outcome(data, msg_type), data.hex()
    assert read > 500 and left > 500          # both paths were exercised


def test_what_is_not_read_here_is_left_to_the_deserializer():
    msg = contract.make_joint_state(1, [0.1, 0.2])
    good = serialize_message(msg)
    big_endian = b'\x00\x00' + good[2:]
    assert fast_decode.joint_state(big_endian) is None
    beyond = bytearray(good)
    beyond[8:12] = (1_000_000_000).to_bytes(4, 'little')        # nanosec not below 10⁹
    assert fast_decode.joint_state(bytes(beyond)) is None
    unicode = contract.make_joint_state(1, [0.1, 0.2], names=('linke_Zylinder_ä', 'right'))
    assert fast_decode.joint_state(serialize_message(unicode)) is None
    huge = bytearray(good)
    huge[20:24] = (1 << 30).to_bytes(4, 'little')                 # 2³⁰ joint names
    assert fast_decode.joint_state(bytes(huge)) is None
    assert fast_decode.joint_state(b'') is None and fast_decode.joint_trajectory(b'\x00\x01')\
        is None


@pytest.mark.ros
def test_a_bounded_subscription_reads_fast_falls_back_and_refuses(ros_env):
    """The wiring: the subscription's raw callback hands the callback the fast decoder's
    message, the deserializer's where the fast one leaves the bytes, and nothing (counted)
    for bytes that are no message or too large."""
    import rclpy

    from segment_lift_ros.nodes import _runtime
    rclpy.init()
    try:
        node = rclpy.create_node('fast_decode_wiring', namespace='/fast_decode_test')
        try:
            problems = _runtime.ProblemLog(node)
            got: list = []
            sub = _runtime.bounded_subscription(node, JointState, 'wired', got.append,
                                                contract.LOOP_QOS, 400, problems)
            plain = contract.make_joint_state(7, [0.1, 0.2])
            unicode = contract.make_joint_state(8, [0.3, 0.4], names=('links_ä', 'rechts'))
            sub.callback(serialize_message(plain))
            sub.callback(serialize_message(unicode))           # left to the deserializer
            sub.callback(b'\x00\x01\x00\x00' + b'\xff' * 40)    # no JointState at all
            sub.callback(serialize_message(contract.make_joint_state(9, [0.5] * 40)))  # > 400 B
            assert [fields(m) for m in got] == [fields(plain), fields(unicode)]
            assert list(got[1].name) == ['links_ä', 'rechts']
            assert problems.counts == {'undecodable': 1, 'oversize': 1}
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
