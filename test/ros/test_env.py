"""Every process starts on loopback DDS in a domain of its own, without overriding the user."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from huygens_ros.errors import ParameterError
from huygens_ros.ros import env as ros_env
from huygens_ros.ros.env import DomainInUse, DomainLease, ros_defaults

TEST_DOMAINS = range(60, 70)


def test_defaults_are_loopback_fast_dds_and_this_prefix() -> None:
    env: dict[str, str] = {}
    assert ros_defaults(env) is env
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["RMW_FASTRTPS_PUBLICATION_MODE"] == "SYNCHRONOUS"
    assert env["AMENT_PREFIX_PATH"] == sys.prefix
    # Loopback loses samples too (a burst fills a reader's shared-memory port): the same
    # reliability timing as off the host.
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(ros_env.FASTDDS_PROFILE)


@pytest.mark.parametrize("leave", [{"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"},
                                   {"ROS_STATIC_PEERS": "10.0.0.2"}])
def test_off_loopback_the_profile_sets_fast_dds_timing(leave: dict[str, str]) -> None:
    env = ros_defaults(dict(leave))
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(ros_env.FASTDDS_PROFILE)


def test_the_fast_dds_profile_is_installed_and_sets_reliability_timing() -> None:
    import xml.etree.ElementTree as ET

    root = ET.parse(ros_env.FASTDDS_PROFILE).getroot()
    ns = {"f": "http://www.eprosima.com"}
    period = root.find("f:profiles/f:data_writer/f:times/f:heartbeat_period", ns)
    assert period is not None  # a tag Fast DDS 3 does not know would be ignored silently
    assert int(period.findtext("f:sec", "", ns)) == 0
    assert 0 < int(period.findtext("f:nanosec", "", ns)) <= 100_000_000


def test_the_users_choices_are_kept() -> None:
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
           "RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS", "AMENT_PREFIX_PATH": "/opt/ros/x",
           "FASTDDS_DEFAULT_PROFILES_FILE": ""}
    ros_defaults(env)
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == ""
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert env["RMW_IMPLEMENTATION"] == "rmw_cyclonedds_cpp"
    assert env["RMW_FASTRTPS_PUBLICATION_MODE"] == "ASYNCHRONOUS"
    assert env["AMENT_PREFIX_PATH"].split(os.pathsep) == [sys.prefix, "/opt/ros/x"]


def test_the_prefix_is_added_once() -> None:
    env = {"AMENT_PREFIX_PATH": os.pathsep.join(["/opt/ros/x", sys.prefix, ""])}
    ros_defaults(env)
    ros_defaults(env)
    assert env["AMENT_PREFIX_PATH"].split(os.pathsep).count(sys.prefix) == 1
    assert "/opt/ros/x" in env["AMENT_PREFIX_PATH"].split(os.pathsep)


def test_the_process_environment_is_the_default(monkeypatch: pytest.MonkeyPatch) -> None:
    # All three restored afterwards: this process's later DDS participants (the system
    # tests' observers) must find the environment the conftest set.
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.delenv("FASTDDS_DEFAULT_PROFILES_FILE", raising=False)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_mine")
    assert ros_defaults() is os.environ
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["RMW_IMPLEMENTATION"] == "rmw_mine"


def free_test_domain() -> DomainLease:
    """A lease on one of the domains kept for tests (another run may hold some)."""
    for d in TEST_DOMAINS:
        try:
            return DomainLease(d)
        except DomainInUse:
            continue
    pytest.skip("every test domain 60..69 is held by another run")


def test_two_leases_in_one_process_get_different_domains() -> None:
    with DomainLease() as a, DomainLease() as b:
        assert a.domain_id != b.domain_id
        assert ros_env.DOMAIN_MIN <= a.domain_id <= ros_env.DOMAIN_MAX
        assert ros_env.DOMAIN_MIN <= b.domain_id <= ros_env.DOMAIN_MAX


def test_a_held_domain_is_refused_until_released() -> None:
    lease = free_test_domain()
    d = lease.domain_id
    with pytest.raises(DomainInUse, match=f"ROS_DOMAIN_ID {d} is taken: another huygens_ros run"):
        DomainLease(d)
    lease.release()
    with DomainLease(d) as again:
        assert again.domain_id == d
    lease.release()  # releasing twice is harmless


def test_an_automatic_lease_skips_a_held_domain() -> None:
    with DomainLease() as first:
        first.release()  # the domain this process tries first is free again...
        with DomainLease(first.domain_id) as held:  # ...and now explicitly held
            with DomainLease() as other:
                assert other.domain_id != held.domain_id


@pytest.mark.parametrize("d", [-1, 102, 214, 233])
def test_a_domain_out_of_range_is_refused(d: int) -> None:
    with pytest.raises(ParameterError, match=r"domain-id.*0\.\.101 or 215\.\.232"):
        DomainLease(d)


@pytest.mark.parametrize("d", [0, 215, 232])
def test_every_ros_domain_may_be_asked_for(d: int) -> None:
    try:
        lease = DomainLease(d)
    except DomainInUse:
        pytest.skip(f"domain {d} is in use here")
    with lease:
        assert lease.domain_id == d


_HOLD = textwrap.dedent("""
    import sys
    from huygens_ros.ros.env import DomainLease
    lease = DomainLease(int(sys.argv[1]))
    print("held", flush=True)
    sys.stdin.read()
""")


def test_a_lease_holds_whatever_tmpdir_says(tmp_path: Path) -> None:
    """Another process with another TMPDIR (so another lock file) still cannot take it."""
    lease = free_test_domain()
    d = lease.domain_id
    lease.release()
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(d)], env=env, text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert holder.stdout is not None and holder.stdin is not None
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(DomainInUse, match="another huygens_ros run"):
            DomainLease(d)
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
    with DomainLease(d):  # the kernel let go of it with the process
        pass


def test_a_domain_in_use_on_the_wire_is_refused_and_skipped() -> None:
    lease = free_test_domain()
    d = lease.domain_id
    lease.release()
    # What a DDS participant 0 of domain d binds (measured with `ss -uanp` here).
    wire = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    wire.bind(("0.0.0.0", 7400 + 250 * d + 10))
    try:
        with pytest.raises(DomainInUse, match=f"port {7400 + 250 * d + 10} is bound"):
            DomainLease(d)
        assert ros_env.on_the_wire(d)
    finally:
        wire.close()
    assert not ros_env.on_the_wire(d)


def test_an_exhausted_pool_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(DomainLease, "_try", lambda self, d: "held")
    with pytest.raises(DomainInUse, match=r"^no free ROS_DOMAIN_ID in 1\.\.101"):
        DomainLease()


def _can_unshare_net() -> str:
    """'' if this process may start a child in a network namespace of its own, else why."""
    if os.geteuid() != 0:
        return "needs root (a network namespace of its own)"
    try:
        r = subprocess.run(["unshare", "--net", "true"], capture_output=True, timeout=10)
    except FileNotFoundError:
        return "no unshare command"
    return "" if r.returncode == 0 else f"unshare --net fails: {r.stderr.decode()[:80]}"


def test_another_network_namespace_is_another_host(tmp_path: Path) -> None:
    """Two hosts of one run lease the same domain: a lease in another network namespace
    (another host, as DDS sees it) must not keep this one from it, whatever files the two
    share (the same TMPDIR here)."""
    why = _can_unshare_net()
    if why:
        pytest.skip(why)
    lease = free_test_domain()
    d = lease.domain_id
    lease.release()
    holder = subprocess.Popen(["unshare", "--net", sys.executable, "-c", _HOLD, str(d)],
                              text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert holder.stdout is not None and holder.stdin is not None
    try:
        assert holder.stdout.readline().strip() == "held"
        with DomainLease(d) as here:  # the other host's lease is not this host's
            assert here.domain_id == d
            with pytest.raises(DomainInUse, match="another huygens_ros run"):
                DomainLease(d)  # but on this host it is held
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
