"""Every process starts on loopback DDS in a domain of its own, without overriding the user."""

from __future__ import annotations

import os
import sys

import pytest

from huygens_ros import ros_env
from huygens_ros.errors import ParameterError
from huygens_ros.ros_env import DomainLease, ros_defaults

TEST_DOMAINS = range(60, 70)


def test_defaults_are_loopback_fast_dds_and_this_prefix() -> None:
    env: dict[str, str] = {}
    assert ros_defaults(env) is env
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    assert env["RMW_FASTRTPS_PUBLICATION_MODE"] == "SYNCHRONOUS"
    assert env["AMENT_PREFIX_PATH"] == sys.prefix


def test_the_users_choices_are_kept() -> None:
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp",
           "RMW_FASTRTPS_PUBLICATION_MODE": "ASYNCHRONOUS", "AMENT_PREFIX_PATH": "/opt/ros/x"}
    ros_defaults(env)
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
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_mine")
    assert ros_defaults() is os.environ
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert os.environ["RMW_IMPLEMENTATION"] == "rmw_mine"


def free_test_domain() -> DomainLease:
    """A lease on one of the domains kept for tests (another run may hold some)."""
    for d in TEST_DOMAINS:
        try:
            return DomainLease(d)
        except ParameterError:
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
    with pytest.raises(ParameterError, match="domain") as e:
        DomainLease(d)
    assert e.value.name == "domain-id" and e.value.value == d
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


@pytest.mark.parametrize("d", [-1, 102, 232])
def test_a_domain_out_of_range_is_refused(d: int) -> None:
    with pytest.raises(ParameterError, match="domain-id"):
        DomainLease(d)
