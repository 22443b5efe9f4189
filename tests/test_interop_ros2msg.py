"""interop.ros2msg: CDR round trips of the standard messages, known bytes and hashes, bad payloads."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from interop import ros2msg as rm
from protocol.messages import LaserScan, OccupancyGrid, Path, Pose2D


def test_store_is_jazzy_and_string_hash_matches_rmw_zenoh_example():
    # rmw_zenoh's design document shows 0/chatter/std_msgs::msg::dds_::String_/RIHS01_df668c74...
    assert rm.typestore().hash_rihs01("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18")


def test_type_hash_form_for_every_type():
    for t in rm.TYPES:
        h = rm.type_hash(t)
        assert h.startswith("RIHS01_") and len(h) == 7 + 64
        int(h[7:], 16)
    assert len({rm.type_hash(t) for t in rm.TYPES}) == len(rm.TYPES)


def test_message_definition_lists_dependencies():
    text = rm.message_definition(rm.ODOMETRY)
    assert text.startswith("std_msgs/Header header\n")
    assert "MSG: geometry_msgs/PoseWithCovariance" in text
    assert "float64[36] covariance" in text


def test_twist_bytes_are_little_endian_cdr():
    # header 00 01 00 00 (CDR_LE), then six float64: linear (1, 0, 0), angular (0, 0, 0.5)
    data = rm.encode(rm.twist(1.0, 0.5), rm.TWIST)
    assert data[:4] == b"\x00\x01\x00\x00"
    assert struct.unpack("<6d", data[4:]) == (1.0, 0.0, 0.0, 0.0, 0.0, 0.5)
    assert rm.twist_from_msg(rm.decode(data, rm.TWIST)) == (1.0, 0.5)


@pytest.mark.parametrize("yaw", [0.0, 0.3, -1.2, math.pi / 2, 3.0, -3.0])
def test_quaternion_yaw_round_trip(yaw):
    q = rm.quaternion_from_yaw(yaw)
    assert math.isclose(q.z * q.z + q.w * q.w, 1.0)
    assert math.isclose(rm.yaw_from_quaternion(q), yaw, abs_tol=1e-12)


def test_yaw_of_a_known_quaternion():
    # 90 degrees about z: (0, 0, sin 45, cos 45)
    class Q:
        x, y, z, w = 0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)

    assert math.isclose(rm.yaw_from_quaternion(Q), math.pi / 2)


def test_stamp_split():
    t = rm.stamp(12.25)
    assert (t.sec, t.nanosec) == (12, 250_000_000)
    assert rm.stamp_s(t) == 12.25
    t = rm.stamp(1.9999999999)
    assert (t.sec, t.nanosec) == (2, 0)
    with pytest.raises(ValueError, match="non-negative"):
        rm.stamp(-1.0)


def test_odometry_round_trip():
    msg = rm.odometry(1.5, -2.0, 0.7, 0.25, -0.1, 100.5, frame_id="odom", child_frame_id="base_footprint")
    od = rm.odom_from_msg(rm.decode(rm.encode(msg, rm.ODOMETRY), rm.ODOMETRY))
    assert (od.x_m, od.y_m, od.v_mps, od.omega_radps, od.stamp_s) == (1.5, -2.0, 0.25, -0.1, 100.5)
    assert math.isclose(od.theta_rad, 0.7, abs_tol=1e-12)
    assert (od.frame_id, od.child_frame_id) == ("odom", "base_footprint")


def test_pose_stamped_round_trip():
    data = rm.encode(rm.pose_stamped(3.0, 4.0, -0.5, 7.0), rm.POSE_STAMPED)
    pose, frame, t = rm.pose2d_from_pose_stamped(rm.decode(data, rm.POSE_STAMPED))
    assert (pose.x, pose.y, frame, t) == (3.0, 4.0, "map", 7.0)
    assert math.isclose(pose.theta, -0.5)


def test_path_round_trip():
    plan = Path.from_array([[0, 0, 0], [1, 0, 0.5], [2, 1, 1.0]], frame_id="map", stamp_s=5.0)
    back = rm.path_from_msg(rm.decode(rm.encode(rm.path(plan), rm.PATH), rm.PATH), kind="global")
    assert back.kind == "global" and back.frame_id == "map" and back.stamp_s == 5.0
    assert [(p.x, p.y) for p in back.poses] == [(0, 0), (1, 0), (2, 1)]
    assert np.allclose([p.theta for p in back.poses], [0, 0.5, 1.0])


def test_laser_scan_round_trip_with_invalid_returns():
    scan = LaserScan(angle_min=-1.0, angle_max=1.0, angle_increment=0.5, range_min=0.1, range_max=10.0,
                     ranges=[1.0, None, 2.5, 9.0, 0.5], stamp_s=3.0, frame_id="base_scan")
    msg = rm.decode(rm.encode(rm.laser_scan(scan), rm.LASER_SCAN), rm.LASER_SCAN)
    assert math.isinf(msg.ranges[1])
    back = rm.laser_scan_from_msg(msg)
    assert back.ranges == [1.0, None, 2.5, 9.0, 0.5]
    assert back.frame_id == "base_scan" and back.stamp_s == 3.0


def test_laser_scan_out_of_range_and_nan_become_none():
    msg = rm.laser_scan(LaserScan(angle_min=0.0, angle_max=0.2, angle_increment=0.1, range_min=0.2,
                                  range_max=3.5, ranges=[1.0, 1.0, 1.0]))
    msg.ranges[:] = np.array([0.05, np.nan, 4.0], dtype=np.float32)
    assert rm.laser_scan_from_msg(msg).ranges == [None, None, None]


def test_occupancy_grid_round_trip():
    cells = np.array([[0, 100, -1], [50, 0, 0]], dtype=np.int8)
    grid = OccupancyGrid.from_cells(cells, 0.05, Pose2D(x=-1.0, y=-2.0, theta=0.0), stamp_s=2.0)
    msg = rm.decode(rm.encode(rm.occupancy_grid(grid), rm.OCCUPANCY_GRID), rm.OCCUPANCY_GRID)
    assert (msg.info.width, msg.info.height) == (3, 2)
    back = rm.occupancy_grid_from_msg(msg)
    assert np.array_equal(back.cells(), cells)
    assert back.info.origin.x == -1.0 and back.info.origin.y == -2.0
    assert math.isclose(back.info.resolution, 0.05, rel_tol=1e-6)


def test_occupancy_grid_with_wrong_cell_count_is_refused():
    grid = OccupancyGrid.from_cells(np.zeros((2, 2)), 0.1, Pose2D(x=0, y=0))
    msg = rm.occupancy_grid(grid)
    msg.info.width = 3
    with pytest.raises(ValueError, match="4 cells but width\\*height = 6"):
        rm.occupancy_grid_from_msg(msg)


def test_tf_round_trip_and_apply():
    t = rm.Transform2D(parent="map", child="odom", x_m=1.0, y_m=2.0, theta_rad=math.pi / 2, stamp_s=1.0)
    data = rm.encode(rm.tf_message([t]), rm.TF_MESSAGE)
    (back,) = rm.transforms_from_msg(rm.decode(data, rm.TF_MESSAGE))
    assert (back.parent, back.child, back.x_m, back.y_m) == ("map", "odom", 1.0, 2.0)
    # a point 1 m ahead in odom is, rotated 90 degrees and shifted, at (1, 3) in map
    x, y, th = back.apply(1.0, 0.0, 0.0)
    assert math.isclose(x, 1.0, abs_tol=1e-12) and math.isclose(y, 3.0) and math.isclose(th, math.pi / 2)


def test_truncated_payload_is_a_cdr_error():
    data = rm.encode(rm.odometry(1, 2, 0, 0, 0, 1.0), rm.ODOMETRY)
    for cut in (0, 3, 10, len(data) // 2, len(data) - 1):
        with pytest.raises(rm.CdrError, match="nav_msgs/msg/Odometry"):
            rm.decode(data[:cut], rm.ODOMETRY)


def test_garbage_and_wrong_type_are_cdr_errors():
    with pytest.raises(rm.CdrError):
        rm.decode(b"\x07\x07\x07\x07" + b"\xff" * 40, rm.PATH)
    twist = rm.encode(rm.twist(1.0, 0.0), rm.TWIST)
    with pytest.raises(rm.CdrError, match="not a valid CDR nav_msgs/msg/Odometry"):
        rm.decode(twist, rm.ODOMETRY)


def test_unsupported_type_is_named():
    with pytest.raises(rm.CdrError, match="unsupported message type 'std_msgs/msg/String'"):
        rm.decode(b"\x00\x01\x00\x00", "std_msgs/msg/String")


def test_non_finite_odometry_is_refused():
    with pytest.raises(ValueError, match="finite"):
        rm.odometry(math.nan, 0, 0, 0, 0, 0.0)


def test_cancel_goal_request_layout():
    # CDR header, 16 uuid bytes, then Time (int32 sec, uint32 nanosec)
    data = rm.encode(rm.cancel_goal_request(bytes(range(16)), 2.5), rm.CANCEL_GOAL_REQUEST)
    assert data[4:20] == bytes(range(16))
    assert struct.unpack("<iI", data[20:28]) == (2, 500_000_000) and len(data) == 28
    zero = rm.decode(rm.encode(rm.cancel_goal_request(), rm.CANCEL_GOAL_REQUEST), rm.CANCEL_GOAL_REQUEST)
    assert bytes(zero.goal_info.goal_id.uuid) == bytes(16) and zero.goal_info.stamp.sec == 0


def test_navigate_through_poses_send_goal_layout_and_round_trip():
    # CDR header, 16 uuid bytes, uint32 pose count, then each PoseStamped: Time, frame_id (uint32 length with
    # the NUL), the float64 pose aligned to 8 from the body's start; the behavior_tree string last
    data = rm.encode(rm.navigate_through_poses_request(bytes(range(16)), [(1.5, -2.0, 0.0), (3.0, 4.0, math.pi)],
                                                       10.25), rm.NAV_THROUGH_POSES_SEND_GOAL_REQUEST)
    assert data[4:20] == bytes(range(16)) and struct.unpack("<I", data[20:24]) == (2,)
    assert struct.unpack("<iII", data[24:36]) == (10, 250_000_000, 4) and data[36:40] == b"map\0"
    assert struct.unpack("<3d", data[44:68]) == (1.5, -2.0, 0.0)
    assert struct.unpack("<4d", data[68:100]) == (0.0, 0.0, 0.0, 1.0)  # yaw 0: the unit quaternion
    assert data[-5:] == b"\x01\0\0\0\0"  # the empty behavior_tree
    goal_id, poses = rm.navigate_through_poses_from_request(rm.decode(data, rm.NAV_THROUGH_POSES_SEND_GOAL_REQUEST))
    assert goal_id == bytes(range(16)) and [(p.x, p.y, f) for p, f in poses] == [(1.5, -2.0, "map"), (3.0, 4.0, "map")]
    assert math.isclose(abs(poses[1][0].theta), math.pi)
    answer = rm.encode(rm.navigate_through_poses_response(True, 7.5), rm.NAV_THROUGH_POSES_SEND_GOAL_RESPONSE)
    assert answer[4] == 1 and struct.unpack("<iI", answer[8:16]) == (7, 500_000_000)
    assert rm.decode(answer, rm.NAV_THROUGH_POSES_SEND_GOAL_RESPONSE).accepted
    with pytest.raises(ValueError, match="at least one pose"):
        rm.navigate_through_poses_request(bytes(16), [], 0.0)


def test_cancel_goal_response_round_trip():
    data = rm.encode(rm.cancel_goal_response(0, [b"\x01" * 16, b"\x02" * 16]), rm.CANCEL_GOAL_RESPONSE)
    assert data[4] == 0  # int8 return_code right after the header
    code, ids = rm.cancel_goal_response_from_msg(rm.decode(data, rm.CANCEL_GOAL_RESPONSE))
    assert code == 0 and ids == [b"\x01" * 16, b"\x02" * 16]


def test_service_types_have_no_type_hash_here():
    with pytest.raises(rm.CdrError, match="unsupported"):
        rm.type_hash(rm.CANCEL_GOAL_REQUEST)


def test_goal_status_array_layout():
    # CDR header, uint32 count, then per goal: 16 uuid bytes, Time (int32 sec, uint32 nanosec), int8 status
    data = rm.encode(rm.goal_status_array([rm.GoalState(bytes(range(16)), 2.5, 4)]), rm.GOAL_STATUS_ARRAY)
    assert data[:4] == b"\x00\x01\x00\x00" and struct.unpack("<I", data[4:8]) == (1,)
    assert data[8:24] == bytes(range(16)) and struct.unpack("<iI", data[24:32]) == (2, 500_000_000)
    assert data[32] == 4 and len(data) == 33
    (g,) = rm.goal_states_from_msg(rm.decode(data, rm.GOAL_STATUS_ARRAY))
    assert g == rm.GoalState(bytes(range(16)), 2.5, 4) and g.name == "SUCCEEDED"
    # the constants of action_msgs/msg/GoalStatus as rosbags' Jazzy definition has them
    cls = rm.typestore().types["action_msgs/msg/GoalStatus"]
    assert {v: getattr(cls, f"STATUS_{n}") for v, n in rm.GOAL_STATUS_NAMES.items()} == {
        v: v for v in rm.GOAL_STATUS_NAMES}


def test_goal_status_out_of_range_is_refused():
    msg = rm.goal_status_array([rm.GoalState(bytes(16), 0.0, 2)])
    msg.status_list[0].status = 7
    with pytest.raises(ValueError, match="goal status 7 is not"):
        rm.goal_states_from_msg(rm.decode(rm.encode(msg, rm.GOAL_STATUS_ARRAY), rm.GOAL_STATUS_ARRAY))
    with pytest.raises(ValueError, match="16-byte"):
        rm.goal_status_array([rm.GoalState(bytes(3), 0.0, 2)])


def test_navigate_to_pose_feedback_layout_and_round_trip():
    msg = rm.navigate_to_pose_feedback(b"\x01" * 16, 1.0, 2.0, 0.5, 3.25, navigation_time_s=4.5,
                                       estimated_time_remaining_s=6.0, number_of_recoveries=2, t_s=7.0)
    data = rm.encode(msg, rm.NAV_TO_POSE_FEEDBACK)
    # ... int16 number_of_recoveries, 2 bytes of padding, float32 distance_remaining (CDR aligns to 4)
    assert struct.unpack("<h2xf", data[-8:]) == (2, 3.25)
    # navigation_time and estimated_time_remaining (two Durations) come just before
    assert struct.unpack("<iIiI", data[-24:-8]) == (4, 500_000_000, 6, 0)
    assert data[4:20] == b"\x01" * 16
    fb = rm.nav_feedback_from_msg(rm.decode(data, rm.NAV_TO_POSE_FEEDBACK))
    assert (fb.goal_id, fb.x_m, fb.y_m, fb.frame_id, fb.distance_remaining_m) == (b"\x01" * 16, 1.0, 2.0, "map", 3.25)
    assert (fb.navigation_time_s, fb.estimated_time_remaining_s, fb.number_of_recoveries) == (4.5, 6.0, 2)
    assert math.isclose(fb.theta_rad, 0.5)


def test_navigate_through_poses_feedback_layout_and_round_trip():
    msg = rm.navigate_through_poses_feedback(b"\x02" * 16, 1.0, 2.0, 0.5, 3.25, 4, navigation_time_s=4.5,
                                             estimated_time_remaining_s=6.0, number_of_recoveries=2, t_s=7.0)
    data = rm.encode(msg, rm.NAV_THROUGH_POSES_FEEDBACK)
    # as NavigateToPose's, then int16 number_of_poses_remaining right after the float32 (Humble and Jazzy)
    assert struct.unpack("<h2xfh", data[-10:]) == (2, 3.25, 4)
    assert struct.unpack("<iIiI", data[-26:-10]) == (4, 500_000_000, 6, 0)
    assert data[4:20] == b"\x02" * 16
    # the same bytes as a NavigateToPose feedback with two bytes more
    to_pose = rm.encode(rm.navigate_to_pose_feedback(b"\x02" * 16, 1.0, 2.0, 0.5, 3.25, navigation_time_s=4.5,
                                                     estimated_time_remaining_s=6.0, number_of_recoveries=2,
                                                     t_s=7.0), rm.NAV_TO_POSE_FEEDBACK)
    assert data[:-2] == to_pose
    fb = rm.through_poses_feedback_from_msg(rm.decode(data, rm.NAV_THROUGH_POSES_FEEDBACK))
    assert (fb.goal_id, fb.x_m, fb.y_m, fb.frame_id, fb.distance_remaining_m, fb.poses_remaining) == (
        b"\x02" * 16, 1.0, 2.0, "map", 3.25, 4)
    assert (fb.navigation_time_s, fb.estimated_time_remaining_s, fb.number_of_recoveries) == (4.5, 6.0, 2)
    assert math.isclose(fb.theta_rad, 0.5)
    msg.feedback.number_of_poses_remaining = -1
    with pytest.raises(ValueError, match="number_of_poses_remaining must be >= 0"):
        rm.through_poses_feedback_from_msg(rm.decode(rm.encode(msg, rm.NAV_THROUGH_POSES_FEEDBACK),
                                                     rm.NAV_THROUGH_POSES_FEEDBACK))
    with pytest.raises(rm.CdrError, match="NavigateThroughPoses_FeedbackMessage"):
        rm.decode(data[:-2], rm.NAV_THROUGH_POSES_FEEDBACK)


def test_navigate_through_poses_results_of_jazzy_and_humble_are_told_apart():
    jazzy = rm.encode(rm.navigate_through_poses_result_response(6, 104, "no valid path"),
                      rm.NAV_THROUGH_POSES_GET_RESULT_RESPONSE)
    # int8 status, one byte of padding, uint16 error_code, then the string: length (with its NUL) and bytes
    assert jazzy[4:] == struct.pack("<bxHI", 6, 104, 14) + b"no valid path\x00"
    humble = rm.encode(rm.navigate_through_poses_result_response(4), rm.NAV_THROUGH_POSES_GET_RESULT_RESPONSE_HUMBLE)
    assert humble[4:] == b"\x04\x00"  # int8 status and std_msgs/Empty's one placeholder byte
    assert rm.through_poses_result_from_response(jazzy) == (6, 104, "no valid path")
    assert rm.through_poses_result_from_response(humble) == (4, None, None)
    with pytest.raises(rm.CdrError, match="NavigateThroughPoses_GetResult_Response"):
        rm.through_poses_result_from_response(jazzy[:4])
    req = rm.encode(rm.navigate_through_poses_result_request(b"\x07" * 16), rm.NAV_THROUGH_POSES_GET_RESULT_REQUEST)
    assert req[4:] == b"\x07" * 16


def test_negative_or_nan_distance_remaining_is_refused():
    msg = rm.navigate_to_pose_feedback(bytes(16), 0.0, 0.0, 0.0, 1.0)
    for bad, match in ((-1.0, ">= 0 m"), (math.nan, "finite")):
        msg.feedback.distance_remaining = bad
        with pytest.raises(ValueError, match=match):
            rm.nav_feedback_from_msg(rm.decode(rm.encode(msg, rm.NAV_TO_POSE_FEEDBACK), rm.NAV_TO_POSE_FEEDBACK))


def test_action_types_have_no_type_hash_here():
    with pytest.raises(rm.CdrError, match="unsupported"):
        rm.type_hash(rm.NAV_TO_POSE_FEEDBACK)


def _tf(parent, child, x, y, th):
    return rm.Transform2D(parent, child, x, y, th, 0.0)


TREE = [_tf("map", "odom", 1.0, 0.5, math.pi / 2), _tf("odom", "base_footprint", 0.9, 0.0, 0.0),
        _tf("base_footprint", "base_link", 0.0, 0.0, 0.0), _tf("base_link", "laser", 0.1, 0.0, math.pi),
        _tf("base_link", "camera", 0.0, 0.2, -math.pi / 2)]


@pytest.mark.parametrize("target, source, want", [
    ("base_footprint", "laser", (0.1, 0.0, math.pi)),  # down a chain of two
    ("map", "laser", (1.0, 1.5, -math.pi / 2)),  # base at map (1, 1.4) facing +y; the laser 0.1 ahead, turned
    ("laser", "map", (1.5, -1.0, math.pi / 2)),  # the inverse of the line above
    ("laser", "camera", (0.1, -0.2, math.pi / 2)),  # two branches below base_link
    ("odom", "odom", (0.0, 0.0, 0.0)),
])
def test_lookup_transform_known_answers(target, source, want):
    t = rm.lookup_transform(TREE, target, source)
    assert (t.parent, t.child) == (target, source)
    assert np.allclose((t.x_m, t.y_m), want[:2], atol=1e-12)
    assert math.isclose(math.remainder(t.theta_rad - want[2], 2 * math.pi), 0.0, abs_tol=1e-12)


def test_lookup_transform_without_a_common_tree_and_with_a_loop():
    assert rm.lookup_transform(TREE, "map", "elsewhere") is None
    assert rm.lookup_transform([*TREE, _tf("world", "other", 1, 1, 0)], "laser", "other") is None
    # a malformed tree with a loop ends instead of running forever
    assert rm.lookup_transform([_tf("a", "b", 1, 0, 0), _tf("b", "a", 1, 0, 0)], "a", "c") is None


def test_compose_and_inverse_give_the_identity():
    t = _tf("a", "b", 0.3, -1.2, 2.0)
    i = t.compose(t.inverse())
    assert (i.parent, i.child) == ("a", "a")
    assert np.allclose((i.x_m, i.y_m, i.theta_rad), 0.0, atol=1e-12)
