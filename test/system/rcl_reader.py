"""What real rclpy nodes receive from parameter files through `--params-file`.

Run as a script: reads JSON {"cases": [{"file": path, "nodes": [full names]}]} on stdin and
prints, per case and node, either {"error": first line} or {"params": {name: [type, value]}}
with doubles as repr() text (JSON has no NaN).  One process and one context serve every
case: each node parses its own `--params-file` with rcl when it is created (node-local
arguments), declares every override it finds (automatically_declare_parameters_from_
overrides) and is asked for them back.
"""

from __future__ import annotations

import json
import os
import sys
from typing import TYPE_CHECKING, Any

from huygens_ros.ros.env import DomainLease, ros_defaults

if TYPE_CHECKING:  # rclpy is imported once the domain is set
    from rclpy.context import Context


def encode(value: object) -> object:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return [encode(v) for v in value]
    return value


def read(context: Context, path: str, fqn: str) -> dict[str, Any]:
    from rclpy.node import Node

    namespace, _, name = fqn.rpartition("/")
    try:
        node = Node(name, namespace=namespace or "/", context=context,
                    cli_args=["--ros-args", "--params-file", path], use_global_arguments=False,
                    automatically_declare_parameters_from_overrides=True,
                    start_parameter_services=False, enable_rosout=False)
    except Exception as e:  # noqa: BLE001  (what the node would die of, reported)
        return {"error": f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"}
    try:
        names = node.list_parameters([], 0).names
        return {"params": {p.name: [p.type_.name, encode(p.value)]
                           for p in node.get_parameters(names)}}
    finally:
        node.destroy_node()


def main() -> int:
    ros_defaults()
    cases = json.load(sys.stdin)["cases"]
    with DomainLease() as lease:
        os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
        import rclpy
        from rclpy.context import Context

        context = Context()
        rclpy.init(args=[], context=context)
        try:
            out = [{fqn: read(context, c["file"], fqn) for fqn in c["nodes"]} for c in cases]
        finally:
            rclpy.shutdown(context=context)
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
