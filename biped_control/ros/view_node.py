"""
The live view's node: the newest `joint_states` (and the floating base's) for a browser.

:class:`ViewNode` reads the plant's copy of its state for viewers (`view/joint_states`; on the
floating base `view/base_state`, `view/<leg>_foot_wrench` and `view/push_acting`: at most the
plant's `view_rate` a second, :mod:`biped_control.ros.view_copy`), never every step's,
best effort with a history of one message, on a reader node that no executor spins: nothing
runs in this process per message (DDS keeps the newest in the reader's history and drops the
one before), and the run's loop never waits for it (a best-effort reader acknowledges
nothing). Both nodes keep the wall clock, so that neither reads the run's /clock.
:class:`LiveServer` serves on ``127.0.0.1`` the page
(:func:`biped_control.report.motion_html.live_payload`: the player of ``motion.html`` in its
live mode, MeshCat's bundle inside, nothing fetched from elsewhere) at ``/`` and at
``/state`` the newest state as JSON (:func:`biped_control.report.motion_html.live_state`; on
the floating base with the marks of its balance,
:class:`biped_control.report.balance_marks.BalanceMarks`), taken and decoded only when a
page asks for it. A page asks at its frame rate: the states in between are
dropped, not the run's steps.
"""

from __future__ import annotations

import dataclasses
import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from biped_control.any_robot.description import UrdfRobot
from biped_control.any_robot.selection import described, selected_robot
from biped_control.config import RobotDescription
from biped_control.contracts.topics import (
    BASE_STATE, FOOT_WRENCHES, JOINT_STATES, PUSH_ACTING, VIEW_PREFIX)
from biped_control.report.balance_marks import BalanceMarks
from biped_control.report.motion_html import (
    live_payload, live_state, render_html, viewer_bundle)
from biped_control.report.robot_page import LiveRobot
from biped_control.ros.robot_topic import wait_for_urdf
from biped_control.ros.view_copy import VIEW_QOS

NODE_NAME = 'biped_view'
#: Only this machine can reach the view.
HOST = '127.0.0.1'


class Latest:
    """The newest message of each topic, taken from the readers when asked; thread-safe."""

    def __init__(self, subscriptions: dict[str, Any]) -> None:
        """Take from `subscriptions` (topic -> a subscription no executor takes from)."""
        self._lock = threading.Lock()
        self._subscriptions = subscriptions
        self._messages: dict[str, Any] = {}
        self.taken = 0

    def newest(self) -> dict[str, Any]:
        """Return the newest message of each topic so far (what came since the last call)."""
        with self._lock:
            for topic, subscription in self._subscriptions.items():
                with subscription.handle:
                    taken = subscription.handle.take_message(subscription.msg_type, False)
                if taken is not None:
                    self._messages[topic] = taken[0]
                    self.taken += topic == JOINT_STATES
            return dict(self._messages)


def _wrench(message: WrenchStamped) -> np.ndarray:
    """Return a WrenchStamped's force [N] and moment [N m] as one (6,) array."""
    force, torque = message.wrench.force, message.wrench.torque
    return np.array([force.x, force.y, force.z, torque.x, torque.y, torque.z])


class Drawing:
    """What the view draws: the paper's biped (on either base) or a robot from its URDF."""

    def __init__(self, description: RobotDescription, robot: UrdfRobot | None) -> None:
        """Draw `robot` (a URDF's) or, for None, the biped of `description`."""
        self.description = description
        self.joint_names = robot.joint_names if robot is not None else description.joint_names
        self._robot = LiveRobot(robot) if robot is not None else None
        #: A floating base's balance marks.
        self.balance = (BalanceMarks(description)
                        if robot is None and description.base == 'floating' else None)

    def payload(self, fps: float) -> dict[str, Any]:
        """Return the live page's data, asking for a state `fps` times a second."""
        if self._robot is not None:
            return self._robot.payload(fps)
        return live_payload(self.description, fps)

    def state(self, t: float, q: np.ndarray, base: np.ndarray | None,
              received: int) -> dict[str, Any]:
        """Return the page's ``state`` of joints `q` at sim time `t` (the torso at `base`)."""
        if self._robot is not None:
            return self._robot.state(t, q, received)
        return live_state(self.description, t, q, base, received)


def state_of(drawing: Drawing, latest: Latest) -> dict[str, Any]:
    """
    Return the ``/state`` reply: the newest state decoded (``{}`` before the first).

    On a floating base, with the copies of the torso's pose and the feet's wrenches, its
    ``marks``: the CoM, ZMP, support polygon, contact forces and push.
    """
    messages = latest.newest()
    if JOINT_STATES not in messages:
        return {}
    msg = messages[JOINT_STATES]
    index = {name: k for k, name in enumerate(msg.name)}
    q = np.array([msg.position[index[name]] if name in index else 0.0
                  for name in drawing.joint_names])
    t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
    base = None
    if BASE_STATE in messages:
        pose = messages[BASE_STATE].pose.pose
        base = np.array([pose.position.x, pose.position.y, pose.position.z,
                         pose.orientation.x, pose.orientation.y, pose.orientation.z,
                         pose.orientation.w])
    state = drawing.state(t, q, base, latest.taken)
    if drawing.balance is not None and base is not None and all(
            topic in messages for topic in FOOT_WRENCHES):
        push = messages.get(PUSH_ACTING)
        state['marks'] = drawing.balance.marks(
            base, q, np.array([_wrench(messages[topic]) for topic in FOOT_WRENCHES]),
            np.zeros(3) if push is None else _wrench(push)[:3])
    return state


class LiveServer:
    """Serves the live page and the newest state on ``HOST:port`` from a thread of its own."""

    def __init__(self, drawing: Drawing, latest: Latest, port: int, fps: float) -> None:
        """Bind ``HOST:port`` (0: any free port) and start serving; OSError if it cannot."""
        page = render_html(drawing.payload(fps), viewer_bundle()).encode('utf-8')

        class Handler(BaseHTTPRequestHandler):
            # Keep-alive: a page's 30 requests a second share one connection and one thread;
            # without Nagle's algorithm, a reply's body does not wait for the client's
            # delayed acknowledgement of its headers (40 ms).
            protocol_version = 'HTTP/1.1'
            disable_nagle_algorithm = True
            # Buffered: the headers and the body leave in one send when the request is
            # done (unbuffered, each was a send of its own and a wake-up of the page).
            wbufsize = 1 << 16

            def do_GET(self) -> None:  # noqa: N802 (the name http.server calls)
                if self.path in ('/', '/index.html'):
                    self._reply(page, 'text/html; charset=utf-8')
                elif self.path.split('?')[0] == '/state':
                    body = json.dumps(state_of(drawing, latest)).encode('utf-8')
                    self._reply(body, 'application/json')
                else:
                    self.send_error(HTTPStatus.NOT_FOUND)

            def _reply(self, body: bytes, kind: str) -> None:
                self.send_response(HTTPStatus.OK)
                self.send_header('Content-Type', kind)
                self.send_header('Content-Length', str(len(body)))
                self.send_header('Cache-Control', 'no-store')
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: Any) -> None:
                """Log nothing per request (a page asks 30 times a second)."""

        self._server = ThreadingHTTPServer((HOST, port), Handler)
        self._server.daemon_threads = True
        self.port = int(self._server.server_address[1])
        self._thread = threading.Thread(target=self._server.serve_forever, name='live-view',
                                        daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """Return the page's address."""
        return f'http://{HOST}:{self.port}/'

    def close(self) -> None:
        """Stop serving and free the port."""
        self._server.shutdown()
        self._server.server_close()
        self._thread.join(timeout=5.0)


class ViewNode(Node):
    """Serves the newest state of the run to browsers (see the module)."""

    def __init__(self, description: RobotDescription, port: int, fps: float,
                 priority: str = 'normal priority') -> None:
        """Read the run's state on a reader node, serve the view on ``HOST:port``; log both."""
        # On the wall clock whatever the parameter file says: on sim time each node would
        # read the run's kHz /clock.
        wall = [Parameter('use_sim_time', Parameter.Type.BOOL, False)]
        super().__init__(NODE_NAME, parameter_overrides=wall)
        if description.robot_description_topic and not description.robot_description:
            text, _ = wait_for_urdf(self, description.robot_description_topic)
            description = described(dataclasses.replace(description, robot_description=text),
                                    joint_names_given=False)
        drawing = Drawing(description, selected_robot(description))
        floating = [BASE_STATE, *FOOT_WRENCHES, PUSH_ACTING]
        topics = [JOINT_STATES] + (floating if drawing.balance is not None else [])
        types = {JOINT_STATES: JointState, BASE_STATE: Odometry, PUSH_ACTING: WrenchStamped,
                 **{topic: WrenchStamped for topic in FOOT_WRENCHES}}
        # Not spun: its subscriptions' messages wait in DDS until a page asks for the newest.
        self._reader = Node(f'{NODE_NAME}_reader', context=self.context,
                            parameter_overrides=wall, start_parameter_services=False,
                            enable_rosout=False)
        self.latest = Latest({topic: self._reader.create_subscription(
            types[topic], VIEW_PREFIX + topic, lambda _message: None, VIEW_QOS)
            for topic in topics})
        self.server = LiveServer(drawing, self.latest, port, fps)
        self.get_logger().info(f'live view on {self.server.url} (following '
                               f"{', '.join(VIEW_PREFIX + topic for topic in topics)}, the "
                               f"plant's copy for viewers; {priority})")

    def stop_work(self) -> None:
        """Stop the server and the reader (run_node calls it on a stop request)."""
        self.server.close()
        self._reader.destroy_node()
