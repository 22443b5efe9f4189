"""The user's commands kept on disk, so a robot process started again gets them back.

A :class:`CommandJournal` keeps, in one small JSON file, the accepted commands a restarted robot needs
to be the robot the user left: the last controller switch, the gain edits since it, every obstacle
edit in order (the moves of one obstacle as its last one, the gain edits merged into one set), and
the last navigation command (a goal, a cancel, or any other command that takes
the robot over from its automatic goals). The file is replaced atomically after each accepted
command. On a restart the robot process applies them again through the same handlers
(:data:`robot.commands.COMMANDS`), in the order controller, gains, obstacles, navigation, so each is
checked again where the robot now stands; one that is refused now (a goal that has become
unreachable, an obstacle that would land on the robot) is reported with its reason and left out.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from protocol import keys

#: the file's layout version
JOURNAL_VERSION = 1


class CommandJournal:
    """The user's commands of one robot that survive its process (see the module doc).

    Parameters
    ----------
    path : str or Path
        The JSON file (created on the first accepted command; its directory must exist).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.controller: str | None = None
        self.gains: list[str] = []
        self.obstacles: list[str] = []
        self.navigation: tuple[str, str] | None = None

    # ------------------------------------------------------------------ recording
    def record(self, topic: str, payload: bytes, user_command: bool) -> bool:
        """Keep the accepted command ``topic`` with its JSON ``payload``; ``user_command``: it took the robot
        over (:attr:`robot.commands.Outcome.user_command`). Returns whether it was kept (and saved)."""
        text = payload.decode("utf-8") if payload else ""
        if topic == keys.CMD_CONTROLLER:
            self.controller, self.gains = text, []  # gains of the previous controller no longer apply
        elif topic == keys.CMD_GAINS:
            self.gains = [_merged_gains(self.gains, text)]
        elif topic == keys.CMD_OBSTACLE:
            self.obstacles = _superseded_moves_dropped(self.obstacles, text) + [text]
        elif user_command:
            self.navigation = (topic, text)
        else:
            return False
        self.save()
        return True

    def keep(self, topic: str, payload: bytes, user_command: bool, log) -> None:
        """:meth:`record`, but a file that cannot be written is logged with ``log(str)``, not raised: the
        command was applied, and refusing it now would tell the user the opposite."""
        try:
            self.record(topic, payload, user_command)
        except OSError as exc:
            log(f"could not keep {topic} for a restart: {exc}")

    def commands(self) -> list[tuple[str, bytes]]:
        """The kept commands in the order they are applied again: controller, gains, obstacles, navigation."""
        out: list[tuple[str, bytes]] = []
        if self.controller is not None:
            out.append((keys.CMD_CONTROLLER, self.controller.encode()))
        out += [(keys.CMD_GAINS, g.encode()) for g in self.gains]
        out += [(keys.CMD_OBSTACLE, o.encode()) for o in self.obstacles]
        if self.navigation is not None:
            out.append((self.navigation[0], self.navigation[1].encode()))
        return out

    def __bool__(self) -> bool:
        return bool(self.commands())

    # ------------------------------------------------------------------ the file
    def to_dict(self) -> dict[str, Any]:
        return {"version": JOURNAL_VERSION, "controller": self.controller, "gains": list(self.gains),
                "obstacles": list(self.obstacles),
                "navigation": None if self.navigation is None else list(self.navigation)}

    def save(self) -> None:
        """Replace the file atomically (write a sibling, then rename it over)."""
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict()), encoding="utf-8")
        os.replace(tmp, self.path)

    def clear(self) -> None:
        """Forget every command and remove the file (a robot's first start)."""
        self.controller, self.gains, self.obstacles, self.navigation = None, [], [], None
        self.path.unlink(missing_ok=True)

    @classmethod
    def load(cls, path: str | Path) -> CommandJournal:
        """The journal in ``path`` (an empty one if there is no file).

        Raises
        ------
        ValueError
            The file is not a journal of this layout (says which part is wrong).
        """
        journal = cls(path)
        if not journal.path.is_file():
            return journal
        try:
            data = json.loads(journal.path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"command journal {journal.path}: not readable JSON ({exc}); delete it to start afresh") from None
        if not isinstance(data, dict) or data.get("version") != JOURNAL_VERSION:
            raise ValueError(f"command journal {journal.path}: not a version-{JOURNAL_VERSION} journal; "
                             "delete it to start afresh")
        nav = data.get("navigation")
        ok = (isinstance(data.get("controller"), str | None) and isinstance(data.get("gains"), list)
              and isinstance(data.get("obstacles"), list)
              and all(isinstance(v, str) for v in [*data["gains"], *data["obstacles"]])
              and (nav is None or (isinstance(nav, list) and len(nav) == 2 and all(isinstance(v, str) for v in nav))))
        if not ok:
            raise ValueError(f"command journal {journal.path}: fields of the wrong type; delete it to start afresh")
        journal.controller = data["controller"]
        journal.gains = list(data["gains"])
        journal.obstacles = list(data["obstacles"])
        journal.navigation = None if nav is None else (nav[0], nav[1])
        return journal


def _merged_gains(kept: list[str], text: str) -> str:
    """One gains payload that sets what ``kept`` and then ``text`` set (each was accepted as a whole on top
    of the gains in force, so the merged set is the set in force after both)."""
    values: dict[str, Any] = {}
    for t in [*kept, text]:
        values.update(json.loads(t).get("values") or {})
    return json.dumps({"values": values})


def _superseded_moves_dropped(kept: list[str], text: str) -> list[str]:
    """``kept`` without the moves of the obstacle that ``text`` moves or removes (a later move puts it
    elsewhere anyway; ids are never given twice in a run), so dragging an obstacle keeps one entry. Adds
    stay, in order: the ids a replay gives are those of the first run."""
    new = json.loads(text)
    if new.get("action") not in ("move", "remove"):
        return kept
    oid = new.get("obstacle_id")
    return [t for t in kept if not ((o := json.loads(t)).get("action") == "move" and o.get("obstacle_id") == oid)]


def restore_commands(node, journal: CommandJournal) -> dict[str, Any]:
    """Apply the commands a previous process of the robot had accepted (``journal``) again on
    ``node`` (a :class:`robot.node.RobotNode`), as if they had just arrived, and report one
    ``restored`` event: which commands came back and which were refused now (each also reported as
    ``command_refused`` with its reason, and left out), held until the service links, as
    :meth:`robot.node.RobotNode.announce` does. What the node's own journal keeps from now on is what
    was applied again. Returns the event's detail."""
    from protocol.messages import CommandReply
    from robot.commands import COMMANDS, Outcome

    restored: list[str] = []
    refused: list[dict[str, str]] = []
    kept: list[tuple[str, bytes, bool]] = []
    for topic, data in journal.commands():
        try:
            outcome = COMMANDS[topic](node.sim, data)
        except Exception as exc:  # noqa: BLE001 - a kept command must never stop the restart
            outcome = Outcome(CommandReply.refuse(f"internal error while applying {topic}: {exc}"))
        node._carry_out(topic, outcome)
        if outcome.reply.accepted:
            restored.append(topic)
            kept.append((topic, data, outcome.user_command))
        else:
            refused.append({"command": topic, "reason": str(outcome.reply.reason)})
    if node.journal is not None:
        node.journal.clear()
        for topic, data, user in kept:
            node.journal.keep(topic, data, user, node.log)
    detail = {"restored": restored, "refused": refused}
    node.announce("restored", **detail)
    return detail


__all__ = ["CommandJournal", "JOURNAL_VERSION", "restore_commands"]
