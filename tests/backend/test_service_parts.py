"""The service's layout: parts with one job and one ``Annotated`` dependency each, a bridge that knows
only its callback, and the Firebase service made in the lifespan from :class:`Settings`."""

from __future__ import annotations

import ast
import typing
from pathlib import Path
from types import SimpleNamespace

from fastapi.params import Depends
from fastapi.testclient import TestClient

import backend.core.deps as deps
from backend.app import create_app
from backend.core.bridge import ZenohBridge
from backend.core.gateway import CommandGateway
from backend.core.hub import Hub
from backend.core.ingest import Ingest
from backend.core.latest import LatestState
from backend.core.maps import MapCache
from backend.core.registry import RobotRegistry
from backend.core.settings import Settings

BACKEND = Path(deps.__file__).resolve().parents[1]

# the parts with one job each: (dependency, the part's class, where the app keeps it)
PARTS = [
    ("IngestDep", Ingest, "ingest"),
    ("RegistryDep", RobotRegistry, "registry"),
    ("MapsDep", MapCache, "maps"),
    ("GatewayDep", CommandGateway, "gateway"),
    ("HubDep", Hub, "hub"),
    ("LatestDep", LatestState, "latest"),
]


def _dependencies() -> dict[str, tuple[type, Depends]]:
    out = {}
    for name, value in vars(deps).items():
        if name.endswith("Dep") and typing.get_origin(value) is typing.Annotated:
            part, *meta = typing.get_args(value)
            (dep,) = [m for m in meta if isinstance(m, Depends)]
            out[name] = (part, dep)
    return out


def test_each_part_has_one_annotated_dependency_that_returns_the_apps_part(tmp_path):
    found = _dependencies()
    for dep_name, part, _ in PARTS:
        assert [n for n, (t, _) in found.items() if t is part] == [dep_name], f"one dependency for {part.__name__}"
    app = create_app(Settings(data_dir=tmp_path, zenoh_enabled=False, retention_days=0))
    conn = SimpleNamespace(app=app)  # what a getter reads of the request or websocket: its app
    with TestClient(app, base_url="http://localhost"):
        for dep_name, part, state_name in PARTS:
            got = found[dep_name][1].dependency(conn)
            assert isinstance(got, part) and got is getattr(app.state, state_name), dep_name


def _backend_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("backend"):
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("backend")}
    return out


def test_the_bridge_gets_a_callback_and_imports_no_part_of_the_service():
    assert _backend_imports(BACKEND / "core" / "bridge.py") == {"backend.core.errors", "backend.core.settings"}
    import inspect

    assert list(inspect.signature(ZenohBridge).parameters) == ["settings", "on_batch"]
    got = []
    bridge = ZenohBridge(Settings(zenoh_enabled=False), lambda batch, source: got.append((batch, source)))
    bridge.on_batch([("robots/r1/status", b"{}")], "zenoh")
    assert got == [([("robots/r1/status", b"{}")], "zenoh")]


def test_closing_the_bridge_ends_its_receive_thread_instead_of_waiting_out_the_join(tmp_path):
    """The receive thread blocks in the subscriber's ``recv()``; closing the bridge ends it at once (the
    session closes the channel) rather than after the join's timeout, which every shutdown waited."""
    from abhsmc.launcher import free_ports

    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    bridge = ZenohBridge(Settings(data_dir=tmp_path, zenoh_listen=[ep], retention_days=0), lambda batch, source: None)
    bridge.start()
    thread = bridge._thread
    assert thread is not None and thread.is_alive()
    alive_after_join = []
    real_join = thread.join

    def join(timeout=None):
        real_join(timeout)
        alive_after_join.append(thread.is_alive())

    thread.join = join
    bridge.close()
    assert alive_after_join == [False], "the join timed out with the thread still blocked in recv()"
    assert bridge.session is None and bridge._thread is None


def test_the_firebase_service_is_made_in_the_lifespan_from_settings(tmp_path):
    settings = Settings(data_dir=tmp_path, zenoh_enabled=False, retention_days=0, firebase_keepalive_s=7.5,
                        firebase_max_pushes=123, firebase_max_values=4567, stream_queue_bytes=65_536, max_streams=9)
    app = create_app(settings)
    assert not hasattr(app.state, "firebase"), "nothing is made before the app starts"
    with TestClient(app, base_url="http://localhost"):
        fb = app.state.firebase
        assert (fb.keepalive_s, fb.max_pushes, fb.max_values, fb.stream_queue_bytes, fb.max_streams) == (
            7.5, 123, 4567, 65_536, 9)
    # and no module of the Firebase package keeps a lock or settings of its own at module level
    for path in sorted((BACKEND / "adapters" / "firebase").glob("*.py")):
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.Assign | ast.AnnAssign) and isinstance(node.value, ast.Call):
                called = ast.unparse(node.value.func)
                assert not called.endswith(("Lock", "RLock", "Settings")), f"{path.name}: {ast.unparse(node)}"
