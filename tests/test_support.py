"""The tests' own tools: per-worker port slices (two pytest-xdist workers never offer the same port) and
the condition wait."""

from __future__ import annotations

import socket

import pytest
from support import PORT_RANGE, free_ports, wait_for, worker_port_range


def test_the_workers_port_slices_are_disjoint_and_below_the_ephemeral_range():
    slices = [worker_port_range("", 3)] + [worker_port_range(f"gw{i}", 3) for i in range(3)]
    ports = [set(s) for s in slices]
    assert all(len(p) == (PORT_RANGE[1] - PORT_RANGE[0]) // 4 for p in ports)
    assert sum(len(p) for p in ports) == len(set().union(*ports))  # no port in two slices
    with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
        low = int(f.read().split()[0])
    assert max(max(p) for p in ports) < low


def test_free_ports_are_distinct_bindable_and_of_this_worker():
    ports = free_ports(5)
    assert len(set(ports)) == 5
    assert all(p in worker_port_range() for p in ports)
    for p in ports:
        with socket.socket() as s:
            s.bind(("127.0.0.1", p))


def test_a_port_in_use_is_not_offered():
    with socket.socket() as s:
        s.bind(("127.0.0.1", free_ports(1)[0]))
        s.listen()
        taken = s.getsockname()[1]
        offered = free_ports(len(worker_port_range()) - 50)  # nearly one whole cycle through the slice
    assert taken not in offered


def test_wait_for_returns_the_value_or_names_what_it_waited_for():
    calls = iter([0, None, "ready"])
    assert wait_for(lambda: next(calls), 5, "the third call", interval_s=0.001) == "ready"
    with pytest.raises(AssertionError, match=r"timed out after 0.05 s waiting for nothing"):
        wait_for(lambda: False, 0.05, "nothing", interval_s=0.01)


def test_the_parallel_schedule_keeps_modules_and_the_browser_package_whole():
    from types import SimpleNamespace

    from tests.conftest import pytest_xdist_make_scheduler

    class Config(SimpleNamespace):
        def getvalue(self, name):
            return getattr(self, name)

    sched = pytest_xdist_make_scheduler(Config(dist="loadfile", tx=["2*popen"], numprocesses=None), log=None)
    scope = sched._split_scope
    assert scope("tests/test_maps.py::test_a[x]") == scope("tests/test_maps.py::test_b") == "tests/test_maps.py"
    assert scope("tests/backend/test_limits.py::test_a") == "tests/backend/test_limits.py"
    assert scope("tests/browser/test_dashboard.py::test_a") == scope("tests/browser/test_mapping.py::test_b")
    assert pytest_xdist_make_scheduler(Config(dist="load"), log=None) is None  # other modes: xdist's own
