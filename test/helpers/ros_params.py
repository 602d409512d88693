"""Read a running node's effective parameters through its parameter services, for tests."""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from helpers.ros_harness import wait_until

_TIMEOUT = 20.0   # s (wall) for a service to appear and answer
_RETRY = 2.0      # s (wall) before a request is sent again


def _call(node: Node, kind: type, name: str, request: Any) -> Any:
    """
    Call service `name` and return its answer, asking again while none comes.

    A request sent the moment the service is discovered can go unanswered: the server's
    reply writer may not yet have matched the client's reader, and the reply is then lost.
    """
    client = node.create_client(kind, name)
    try:
        assert client.wait_for_service(_TIMEOUT), f'service {name} did not appear'
        deadline = time.monotonic() + _TIMEOUT
        while True:
            future = client.call_async(request)
            try:
                wait_until(future.done, _RETRY, f'an answer of {name}')
                return future.result()
            except AssertionError:
                client.remove_pending_request(future)
                if time.monotonic() > deadline:
                    raise
    finally:
        node.destroy_client(client)


def node_parameters(node: Node, fqn: str) -> dict[str, Any]:
    """Return {name: value} of every parameter node `fqn` has, via its own services."""
    names = list(_call(node, ListParameters, f'{fqn}/list_parameters',
                       ListParameters.Request()).result.names)
    values = _call(node, GetParameters, f'{fqn}/get_parameters',
                   GetParameters.Request(names=names)).values
    return {name: parameter_value_to_python(value) for name, value in zip(names, values)}
