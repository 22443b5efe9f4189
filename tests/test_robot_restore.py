"""A restarted robot gets the user's commands back: the accepted controller, gains, obstacle edits and the
last goal are kept in a journal file and applied again, in that order, through the same command handlers;
one that is refused now is reported with its reason and left out."""

from __future__ import annotations

import json

import pytest

zenoh = pytest.importorskip("zenoh")

from support import free_ports  # noqa: E402
from test_robot_node import WORLD, running_node  # noqa: E402

from protocol import keys  # noqa: E402
from robot.restore import CommandJournal, restore_commands  # noqa: E402
from zenohsec.config import make_config  # noqa: E402


def _b(obj) -> bytes:
    return json.dumps(obj).encode()


def test_the_journal_keeps_what_a_restart_needs_in_order(tmp_path):
    j = CommandJournal(tmp_path / "r.json")
    assert not j and not (tmp_path / "r.json").exists()
    assert j.record(keys.CMD_GAINS, _b({"values": {"k2": 30.0}}), False)
    assert j.record(keys.CMD_CONTROLLER, _b({"controller_id": "bhsmc"}), False)  # drops the gains before it
    assert j.record(keys.CMD_GAINS, _b({"values": {"k2": 3.0}}), False)
    assert j.record(keys.CMD_GOAL, _b({"x_m": 1.0, "y_m": 2.0}), True)
    assert j.record(keys.CMD_OBSTACLE, _b({"action": "remove", "obstacle_id": "a"}), False)
    assert j.record(keys.CMD_CANCEL, b"", True)  # the last navigation command wins
    assert not j.record("cmd/unknown", b"{}", False)
    expected = [(keys.CMD_CONTROLLER, _b({"controller_id": "bhsmc"})), (keys.CMD_GAINS, _b({"values": {"k2": 3.0}})),
                (keys.CMD_OBSTACLE, _b({"action": "remove", "obstacle_id": "a"})), (keys.CMD_CANCEL, b"")]
    assert j.commands() == expected
    assert CommandJournal.load(j.path).commands() == expected, "the file round-trips"
    # dragging an obstacle keeps its last move; gain edits merge into the set in force
    for x in (1.0, 2.0, 3.0):
        j.record(keys.CMD_OBSTACLE, _b({"action": "move", "obstacle_id": "b", "x_m": x, "y_m": 0.0}), False)
    j.record(keys.CMD_OBSTACLE, _b({"action": "move", "obstacle_id": "c", "x_m": 9.0, "y_m": 0.0}), False)
    j.record(keys.CMD_GAINS, _b({"values": {"k1": 2.0}}), False)
    j.record(keys.CMD_GAINS, _b({"controller_id": "bhsmc", "values": {"k2": 4.0}}), False)
    kept = j.commands()
    assert [json.loads(d) for t, d in kept if t == keys.CMD_OBSTACLE] == [
        {"action": "remove", "obstacle_id": "a"}, {"action": "move", "obstacle_id": "b", "x_m": 3.0, "y_m": 0.0},
        {"action": "move", "obstacle_id": "c", "x_m": 9.0, "y_m": 0.0}]
    assert [json.loads(d) for t, d in kept if t == keys.CMD_GAINS] == [{"values": {"k2": 4.0, "k1": 2.0}}]
    j.clear()
    assert not j.path.exists() and CommandJournal.load(j.path).commands() == []


def test_a_broken_journal_is_named(tmp_path):
    p = tmp_path / "r.json"
    p.write_text("{nope")
    with pytest.raises(ValueError, match="not readable JSON.*delete it"):
        CommandJournal.load(p)
    p.write_text(json.dumps({"version": 1, "controller": None, "gains": [3], "obstacles": [], "navigation": None}))
    with pytest.raises(ValueError, match="wrong type"):
        CommandJournal.load(p)


def test_a_new_process_gets_goal_gains_controller_and_obstacles_back(repo_root, tmp_path):
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    journal = CommandJournal(tmp_path / "robot.json")
    with running_node(repo_root / WORLD, "restoretest", journal=journal) as (rec, node, sim):
        def cmd(topic, body):
            from protocol.messages import CommandReply

            reply = CommandReply.from_bytes(rec.query(keys.key("restoretest", topic), body))
            assert reply.accepted, reply.reason
            return reply

        cmd(keys.CMD_CONTROLLER, {"controller_id": "bhsmc"})
        cmd(keys.CMD_GAINS, {"values": {"k2": 3.5}})
        oid = cmd(keys.CMD_OBSTACLE, {"action": "add", "shape": "circle", "x_m": 0.0, "y_m": 3.0,
                                      "radius_m": 0.2}).detail["obstacle_id"]
        cmd(keys.CMD_OBSTACLE, {"action": "move", "obstacle_id": oid, "x_m": 0.4, "y_m": 3.1})
        cmd(keys.CMD_GOAL, {"x_m": -1.0, "y_m": 3.5, "theta_rad": 0.5})
        before = {"gains": sim.current_gains(), "obstacles": sim.obstacles(), "status": sim.status()}
    assert before["status"]["controller_id"] == "bhsmc" and before["gains"]["k2"] == 3.5

    fresh = NavSimulation.from_file(repo_root / WORLD, record=False)
    assert fresh.status()["controller_id"] == "abhsmc" and fresh.status()["goal"] != [-1.0, 3.5, 0.5]
    port = free_ports(1)[0]
    session = zenoh.open(make_config("peer", listen=[f"tcp/127.0.0.1:{port}"]))
    again = CommandJournal(journal.path)
    node2 = RobotNode(fresh, "restoretest", session, auto_goals=[(0.0, 0.0, None)], log=lambda m: None,
                      journal=again)
    try:
        detail = restore_commands(node2, CommandJournal.load(journal.path))
        assert detail == {"restored": [keys.CMD_CONTROLLER, keys.CMD_GAINS, keys.CMD_OBSTACLE, keys.CMD_OBSTACLE,
                                       keys.CMD_GOAL], "refused": []}
        assert fresh.status()["controller_id"] == "bhsmc"
        assert fresh.current_gains() == before["gains"]
        # the user's obstacle (the world's own, such as one that appears near the goal, follow the drive)
        mine = [o for o in before["obstacles"] if o["id"] == oid]
        assert len(mine) == 1 and [o for o in fresh.obstacles() if o["id"] == oid] == mine, "same id, same place"
        assert fresh.status()["goal"] == [-1.0, 3.5, 0.5]
        assert node2._user_took_over, "a restored goal stops the automatic goals"
        # the summary is held until the service links (nothing subscribes here), after run_started
        assert [e["kind"] for e in node2._announced] == ["run_started", "restored"]
        assert node2._announced[1]["detail"] == detail
        assert again.commands() == CommandJournal.load(journal.path).commands(), "kept again for the next restart"
    finally:
        node2.close()
        session.close()


def test_a_command_refused_now_is_reported_and_dropped(repo_root, tmp_path):
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    sim = NavSimulation.from_file(repo_root / WORLD, record=False)
    occ = sim.occupancy_map
    import numpy as np

    iy, ix = np.argwhere(occ.grid >= 65)[0]
    wx, wy = occ.cell_to_world(ix, iy)
    j = CommandJournal(tmp_path / "r.json")
    j.record(keys.CMD_GAINS, _b({"values": {"k2": 31.5}}), False)
    j.record(keys.CMD_GOAL, _b({"x_m": float(wx), "y_m": float(wy)}), True)  # a goal in a wall
    session = zenoh.open(make_config("peer", listen=[f"tcp/127.0.0.1:{free_ports(1)[0]}"]))
    kept = CommandJournal(tmp_path / "kept.json")
    node = RobotNode(sim, "restoretest", session, log=lambda m: None, journal=kept)
    try:
        detail = restore_commands(node, j)
        assert detail["restored"] == [keys.CMD_GAINS]
        (refused,) = detail["refused"]
        assert refused["command"] == keys.CMD_GOAL and refused["reason"]
        assert sim.current_gains()["k2"] == 31.5
        assert [e["kind"] for e in node._announced][-1:] == ["restored"]
        assert kept.commands() == [(keys.CMD_GAINS, _b({"values": {"k2": 31.5}}))], "the refused goal is not kept"
    finally:
        node.close()
        session.close()


def test_a_restarted_robot_gets_its_mission_back_from_the_first_waypoint(repo_root, tmp_path):
    """A mission is the user's last navigation command like a goal: kept, and driven again from its first
    waypoint by the restarted process (a later goal would replace it in the journal)."""
    from nav.navsim import NavSimulation
    from robot.node import RobotNode

    mission = {"waypoints": [{"x_m": -1.0, "y_m": 3.5}, {"x_m": 0.5, "y_m": 3.0, "wait_s": 1.0}], "loop": True,
               "mission_id": "patrol"}
    j = CommandJournal(tmp_path / "r.json")
    j.record(keys.CMD_GOAL, _b({"x_m": 0.0, "y_m": 1.0}), True)
    j.record(keys.CMD_MISSION, _b(mission), True)  # replaces the goal as the last navigation command
    assert [t for t, _ in CommandJournal.load(j.path).commands()] == [keys.CMD_MISSION]
    sim = NavSimulation.from_file(repo_root / WORLD, record=False)
    session = zenoh.open(make_config("peer", listen=[f"tcp/127.0.0.1:{free_ports(1)[0]}"]))
    node = RobotNode(sim, "restoretest", session, log=lambda m: None, journal=CommandJournal(tmp_path / "k.json"))
    try:
        detail = restore_commands(node, CommandJournal.load(j.path))
        assert detail == {"restored": [keys.CMD_MISSION], "refused": []}
        state = sim.mission.state()
        assert state["mission_id"] == "patrol" and state["index"] == 0 and state["count"] == 2 and state["loop"]
        assert sim.status()["goal"][:2] == [-1.0, 3.5], "driving to the first waypoint again"
    finally:
        node.close()
        session.close()
