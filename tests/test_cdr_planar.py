"""The directly packed CDR of a recording's per-sample messages is byte for byte what rosbags' type store
serializes for the same message objects, over random values, frame names of every length (each length
shifts the alignment of what follows) and non-ASCII names; and it decodes with rosbags."""

from __future__ import annotations

import math
import random

import pytest

from interop import cdr_planar, ros2msg
from interop.mcap_export import (
    TELEMETRY_CDR_FIELDS,
    TELEMETRY_TYPE,
    record_typestore,
    telemetry_cdr_values,
    telemetry_encoder,
)

NAMES = ["", "m", "map", "odom", "base_link", "base_footprint", "robot7/odom", "kö_rper", "x" * 37]


def _values(rng: random.Random):
    x, y = rng.uniform(-50, 50), rng.uniform(-50, 50)
    th = rng.uniform(-10, 10)
    return x, y, th, rng.uniform(-1, 1), rng.uniform(-3, 3), rng.uniform(0, 2e9)


def test_planar_messages_are_the_type_stores_bytes():
    rng = random.Random(7)
    for _ in range(300):
        x, y, th, v, w, t = _values(rng)
        a, b = rng.choice(NAMES), rng.choice(NAMES)
        assert cdr_planar.odometry(x, y, th, v, w, t, a, b) == ros2msg.encode(
            ros2msg.odometry(x, y, th, v, w, t, frame_id=a, child_frame_id=b), ros2msg.ODOMETRY)
        assert cdr_planar.twist(v, w) == ros2msg.encode(ros2msg.twist(v, w), ros2msg.TWIST)
        assert cdr_planar.pose_stamped(x, y, th, t, a) == ros2msg.encode(
            ros2msg.pose_stamped(x, y, th, t, a), ros2msg.POSE_STAMPED)
        tfs = [ros2msg.Transform2D(rng.choice(NAMES), rng.choice(NAMES), *_values(rng)[:3], t + k)
               for k in range(rng.randrange(0, 4))]
        assert cdr_planar.tf_message(tfs) == ros2msg.encode(ros2msg.tf_message(tfs), ros2msg.TF_MESSAGE)
    # a stamp's nanoseconds rounding up to the next second, and time zero
    for t in (0.0, 1.9999999999, 1765540000.9999999):
        assert cdr_planar.pose_stamped(1, 2, 3, t) == ros2msg.encode(ros2msg.pose_stamped(1, 2, 3, t),
                                                                       ros2msg.POSE_STAMPED)
    msg = ros2msg.decode(cdr_planar.odometry(1.5, -2.0, 0.7, 0.3, -0.2, 12.25, "odom", "base"), ros2msg.ODOMETRY)
    o = ros2msg.odom_from_msg(msg)
    assert (o.x_m, o.y_m, o.v_mps, o.omega_radps, o.stamp_s, o.frame_id, o.child_frame_id) == (
        1.5, -2.0, 0.3, -0.2, 12.25, "odom", "base")
    assert o.theta_rad == pytest.approx(0.7, abs=1e-15)


def test_planar_messages_refuse_what_the_builders_refuse():
    for bad in (math.nan, math.inf):
        for call, args in ((cdr_planar.odometry, (bad, 0, 0, 0, 0, 1.0)), (cdr_planar.twist, (0, bad)),
                           (cdr_planar.pose_stamped, (0, bad, 0, 1.0)),
                           (cdr_planar.tf_message, ([ros2msg.Transform2D("a", "b", 0, 0, bad, 1.0)],))):
            with pytest.raises(ValueError, match="must be finite"):
                call(*args)
    with pytest.raises(ValueError, match="non-negative"):
        cdr_planar.pose_stamped(0, 0, 0, -1.0)
    with pytest.raises(ValueError, match="kind must be"):
        cdr_planar.flat_encoder([("a", "float32")])


def test_telemetry_record_is_the_type_stores_bytes():
    store = record_typestore()
    cls = store.types[TELEMETRY_TYPE]
    encode = telemetry_encoder()
    rng = random.Random(3)
    for _ in range(200):
        sample = {}
        for name, kind in TELEMETRY_CDR_FIELDS:
            if rng.random() < 0.3:
                continue  # not carried: NaN, -1 or empty
            sample[name] = (rng.choice(NAMES) if kind == "string" else rng.randrange(0, 2**40) if kind == "int64"
                            else rng.uniform(-1e3, 1e3))
        fields = telemetry_cdr_values(sample)
        want = bytes(store.serialize_cdr(cls(**fields), TELEMETRY_TYPE))
        got = encode(fields)
        assert got == want
        back = store.deserialize_cdr(got, TELEMETRY_TYPE)
        for name, value in fields.items():
            v = getattr(back, name)
            assert (math.isnan(v) and math.isnan(value)) if isinstance(value, float) and math.isnan(value) else v == value
