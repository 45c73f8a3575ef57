"""A real clock node tells what its parameters are (as `ros2 param describe` would ask it)
and refuses a change to them; a value out of a descriptor's range gets the table's words."""

from __future__ import annotations

import math
import subprocess
from collections.abc import Iterator
from typing import Any

import pytest
from conftest import env

from huygens_ros.cli.processes import executable
from huygens_ros.ros.env import DomainLease, ros_defaults

TIMEOUT = 30.0


def _call(node: Any, ctx: Any, srv: type, name: str, request: Any) -> Any:
    from rclpy.executors import SingleThreadedExecutor

    client = node.create_client(srv, name)
    assert client.wait_for_service(timeout_sec=TIMEOUT), f"{name} never appeared"
    future = client.call_async(request)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.spin_until_future_complete(future, timeout_sec=TIMEOUT)
    executor.remove_node(node)
    assert future.done(), f"{name} did not answer"
    return future.result()


@pytest.fixture(scope="module")
def clock_1() -> Iterator[tuple[Any, Any]]:
    """clock_1 of a pair, waiting for its peer (long enough for the test), and a client
    node of the test's own in its domain."""
    import rclpy

    with DomainLease() as lease:
        e = {**ros_defaults(env()), "ROS_DOMAIN_ID": str(lease.domain_id)}
        proc = subprocess.Popen(
            [*executable("clock"), "--ros-args", "-r", "__node:=clock_1",
             "-p", "startup_timeout:=120.0", "-p", "omega:=4.5"],
            env=e, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
            text=True)
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=lease.domain_id)
        node = rclpy.create_node("param_client", context=ctx)
        try:
            yield node, ctx
            assert proc.poll() is None, proc.communicate()[1][-2000:]
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
            proc.terminate()
            try:
                proc.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


def test_describe_parameters_tells_meaning_type_and_range(clock_1: tuple[Any, Any]) -> None:
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters

    node, ctx = clock_1
    names = ["mu", "seed", "quiet_time", "stop_mode", "periods", "coupling"]
    got = _call(node, ctx, DescribeParameters, "/clock_1/describe_parameters",
                DescribeParameters.Request(names=names)).descriptors
    d = {x.name: x for x in got}
    assert set(d) == set(names)
    assert all(x.read_only for x in got)
    assert "dry friction" in d["mu"].description
    assert d["mu"].type == ParameterType.PARAMETER_DOUBLE
    (r,) = d["mu"].floating_point_range
    assert r.from_value == 0.0 and math.isinf(r.to_value)
    assert "h*omega/4" in d["mu"].additional_constraints
    (i,) = d["seed"].integer_range
    assert i.from_value == 0 and i.to_value == 2**63 - 1
    # (0, 1] has no ROS range (its bounds are inclusive): the rule is said in words.
    assert not d["quiet_time"].floating_point_range
    assert d["quiet_time"].additional_constraints == "in (0, 1] s"
    assert d["stop_mode"].additional_constraints == "one of hold, run_down"
    assert "set by huygens-rig" in d["periods"].description
    assert d["coupling"].type == ParameterType.PARAMETER_DOUBLE_ARRAY


def test_parameters_are_read_only(clock_1: tuple[Any, Any]) -> None:
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter

    node, ctx = clock_1
    values = _call(node, ctx, GetParameters, "/clock_1/get_parameters",
                   GetParameters.Request(names=["omega"])).values
    assert values[0].double_value == 4.5
    request = SetParameters.Request(parameters=[Parameter("omega", value=5.0).to_parameter_msg()])
    (result,) = _call(node, ctx, SetParameters, "/clock_1/set_parameters", request).results
    assert not result.successful and "read-only" in result.reason


@pytest.mark.parametrize(("exe", "node", "arg", "says"), [
    ("clock", "clock_1", "seed:=-1", "'seed' = -1 is invalid: must be an integer >= 0"),
    ("clock", "clock_1", "mu:=-0.5", "'mu' = -0.5 is invalid: must be >= 0"),
    ("analyzer", "analyzer", "window:=200000", "must be an integer in 1..100000"),
    ("photogate", "photogate", "timing_uncertainty:=-1.0", "must be >= 0 s (0 = exact times)"),
])
def test_a_value_out_of_its_range_is_named_as_the_table_says(
        exe: str, node: str, arg: str, says: str) -> None:
    """The descriptor's range refuses it first; the node says why in the table's words."""
    with DomainLease() as lease:
        e = {**ros_defaults(env()), "ROS_DOMAIN_ID": str(lease.domain_id)}
        r = subprocess.run([*executable(exe), "--ros-args", "-r", f"__node:={node}",
                            "-p", arg], env=e, capture_output=True, text=True, timeout=60,
                           stdin=subprocess.DEVNULL)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr[-2000:]
    assert says in lines[0] and "error: parameter" in lines[0], lines
