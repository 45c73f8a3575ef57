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


LOOPBACK = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT",
            "FASTDDS_DEFAULT_PROFILES_FILE": str(ros_env.LOOPBACK_PROFILE)}


def test_defaults_are_loopback_fast_dds_and_this_prefix() -> None:
    env: dict[str, str] = {}
    assert ros_defaults(env) is env
    assert {k: env[k] for k in LOOPBACK} == LOOPBACK  # loopback, without shared memory
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["RMW_FASTRTPS_PUBLICATION_MODE"] == "SYNCHRONOUS"
    assert env["AMENT_PREFIX_PATH"] == sys.prefix
    assert not ros_env.leaves_host(env)
    assert ros_defaults(dict(env)) == env  # once is enough


@pytest.mark.parametrize("asked", [
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
    {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **LOOPBACK},  # the range asked again
])
def test_localhost_asked_for_is_given_without_shared_memory(asked: dict[str, str]) -> None:
    env = ros_defaults(dict(asked))
    assert {k: env[k] for k in LOOPBACK} == LOOPBACK


@pytest.mark.parametrize(("later", "range_"), [
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, "SUBNET"),
    ({"ROS_STATIC_PEERS": "10.0.0.2"}, "LOCALHOST"),
])
def test_a_range_asked_for_later_drops_the_loopback_profile(later: dict[str, str],
                                                            range_: str) -> None:
    """An environment the defaults were set in once (a process's own, inherited by what it
    starts) that asks to leave the host gets the off-host profile, not loopback's."""
    env = ros_defaults({})
    env.update(later)
    ros_defaults(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == range_
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(ros_env.FASTDDS_PROFILE)
    assert ros_env.leaves_host(env)


@pytest.mark.parametrize("own", [{"FASTDDS_DEFAULT_PROFILES_FILE": "/etc/mine.xml"},
                                 {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}])
def test_localhost_stays_rmws_own_with_the_users_profile_or_rmw(own: dict[str, str]) -> None:
    env = ros_defaults({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **own})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env.get("FASTDDS_DEFAULT_PROFILES_FILE") == own.get("FASTDDS_DEFAULT_PROFILES_FILE")
    assert not ros_env.leaves_host(env)


def test_the_loopback_profile_is_udp_on_127_0_0_1_only() -> None:
    import xml.etree.ElementTree as ET

    ns = {"f": "http://www.eprosima.com"}
    root = ET.parse(ros_env.LOOPBACK_PROFILE).getroot()
    (transport,) = root.findall("f:profiles/f:transport_descriptors/f:transport_descriptor", ns)
    assert transport.findtext("f:type", "", ns) == "UDPv4"
    allowed = transport.findall("f:interfaceWhiteList/f:address", ns)
    assert [a.text for a in allowed] == ["127.0.0.1"]
    rtps = root.find("f:profiles/f:participant/f:rtps", ns)
    assert rtps is not None and rtps.findtext("f:useBuiltinTransports", "", ns) == "false"
    used = [t.text for t in rtps.findall("f:userTransports/f:transport_id", ns)]
    assert used == [transport.findtext("f:transport_id", "", ns)]
    for where in ("metatrafficUnicastLocatorList", "initialPeersList"):
        found = rtps.findall(f"f:builtin/f:{where}/f:locator/f:udpv4/f:address", ns)
        assert [a.text for a in found] == ["127.0.0.1"], where


TALKER = textwrap.dedent("""
    import os, re, sys, time
    import rclpy
    from std_msgs.msg import Int64
    from huygens_ros.ros.env import ros_defaults
    ros_defaults()
    rclpy.init()
    node = rclpy.create_node("talker_" + sys.argv[1])
    heard = set()
    node.create_subscription(Int64, "/t", lambda m: heard.add(m.data), 10)
    pub = node.create_publisher(Int64, "/t", 10)
    deadline = time.monotonic() + 30
    while heard != {1, 2} and time.monotonic() < deadline:
        pub.publish(Int64(data=int(sys.argv[1])))
        rclpy.spin_once(node, timeout_sec=0.05)
    for _ in range(20):  # the other may still wait to hear this one
        pub.publish(Int64(data=int(sys.argv[1])))
        rclpy.spin_once(node, timeout_sec=0.05)
    inodes = {os.readlink(f"/proc/self/fd/{fd}")[8:-1] for fd in os.listdir("/proc/self/fd")
              if os.path.exists(f"/proc/self/fd/{fd}")}
    rows = [line.split() for line in open("/proc/net/udp").read().splitlines()[1:]]
    local = {row[1].split(":")[0] for row in rows if row[9] in inodes}
    shm = re.findall(r"fastdds_\\w+", open("/proc/self/maps").read())
    print(sorted(heard), sorted(local), len(shm))
""")


def test_two_processes_talk_over_loopback_udp_alone(tmp_path: Path) -> None:
    """What the defaults give a real rclpy process: it hears another, every socket it has is
    bound to 127.0.0.1, and it maps no shared memory of Fast DDS's."""
    script = tmp_path / "talker.py"
    script.write_text(TALKER)
    e = {k: v for k, v in os.environ.items() if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                          "FASTDDS_DEFAULT_PROFILES_FILE")}
    with free_test_domain() as lease:
        e["ROS_DOMAIN_ID"] = str(lease.domain_id)
        procs = [subprocess.Popen([sys.executable, str(script), str(k)], env=e, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE)
                 for k in (1, 2)]
        outs = [p.communicate(timeout=60) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        assert out.split("\n")[0] == "[1, 2] ['0100007F'] 0", (out, err)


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
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"  # not Fast DDS's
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
