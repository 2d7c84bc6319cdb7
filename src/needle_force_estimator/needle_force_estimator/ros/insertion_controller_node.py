"""``insertion_controller``: the Insert action -- insert until a puncture, a force, a depth.

Serves ``insert`` (needle_msgs/action/Insert). While a goal runs it commands the robot through
``insertion_velocity`` (geometry_msgs/TwistStamped, ``twist.linear.z`` = the goal's speed [m/s],
sent with every cutting-force estimate, zero once stopped), the set-point ``robot_sim
profile:=commanded`` takes -- and any robot driver that takes the same topic. It reads
``velocity`` (needle_msgs/VelocityEstimate: the needle's position and speed) and
``cutting_force`` (needle_msgs/CuttingForce: tip force, tip depth, phase, punctures) and stops
when the goal's condition holds (needle_force_estimator.control.insertion). Feedback goes out
with every cutting-force estimate; the result, once the needle is at rest (or ``rest_timeout``
passed), says why and where it stopped. ``insertion/status`` (needle_msgs/InsertionStatus)
publishes the same with every estimate, for bags and Rerun.

Goals: a goal that asks for too much (speed beyond ``max_speed``, a non-finite value), or comes
while no robot subscribes to ``insertion_velocity`` (robot_sim plays a profile: start it with
``profile:=commanded``) or no cutting-force estimate arrived within ``estimate_timeout``, is
rejected, logged and counted. A new goal preempts the running one (its result: PREEMPTED,
aborted). Cancel stops the needle; the goal ends canceled once it is at rest. If the estimates
stop, the goal stops (ESTIMATES_LOST) -- and with them the commands, so the robot's own
command timeout stops it even if this node dies.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any

from geometry_msgs.msg import TwistStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from needle_common import diagnostics, ros_support
from needle_msgs.action import Insert
from needle_msgs.msg import CuttingForce, InsertionStatus, VelocityEstimate

from ..control import insertion as control
from .conversions import CUTTING, VELOCITY, estimate_sample, ns_to_stamp
from .live_node import EstimatorNode

TOPICS = (('in', 'velocity', 'needle_msgs/msg/VelocityEstimate (reliable)'),
          ('in', 'cutting_force', 'needle_msgs/msg/CuttingForce (reliable)'),
          ('out', 'insertion_velocity', 'geometry_msgs/msg/TwistStamped: linear.z [m/s], to '
           'the robot'),
          ('out', 'insertion/status', 'needle_msgs/msg/InsertionStatus (reliable)'),
          ('act', 'insert', 'needle_msgs/action/Insert'))
_POSITION = VELOCITY.names.index('position')
_VELOCITY = VELOCITY.names.index('velocity_fast')
_TIP_FORCE = CUTTING.names.index('cutting_force')
_TIP_DEPTH = CUTTING.names.index('tip_depth')
_PHASE = CUTTING.names.index('phase')
_PUNCTURES = CUTTING.names.index('puncture_count')


class _Active:
    """A goal being executed: its handle, its :class:`Insertion`, the future its execute awaits."""

    def __init__(self, handle: ServerGoalHandle, insertion: control.Insertion,
                 done: Future) -> None:
        self.handle = handle
        self.insertion = insertion
        self.done = done
        self.started = True  # the next status carries EVENT_START
        self.stop_reported = False  # a status carried EVENT_STOP


class InsertionControllerNode(EstimatorNode):
    """Thin wrapper: the Insert action server around :class:`Insertion`."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare parameters; create the subscriptions, publishers, action server, timer."""
        super().__init__('insertion_controller', ['velocity', 'cutting_force'], **kwargs)
        self.params = ros_support.ConfigParameters(self, control.ControllerConfig)
        self.command_pub = self.create_publisher(
            TwistStamped, 'insertion_velocity',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.status_pub = self.output(InsertionStatus, 'insertion/status')
        self.active: _Active | None = None
        self.goals: Counter[str] = Counter()
        self._position = math.nan
        self._velocity = math.nan
        self._punctures = 0
        self._last_cutting = -math.inf  # steady clock of the newest cutting-force estimate
        self._twist = TwistStamped()
        self._twist.header.frame_id = 'needle'
        self.subscribe(VelocityEstimate, 'velocity', self._on_velocity, sensor=False)
        self.subscribe(CuttingForce, 'cutting_force', self._on_cutting, sensor=False)
        self.server = ActionServer(
            self, Insert, 'insert', execute_callback=self._execute,
            goal_callback=self._on_goal, handle_accepted_callback=self._on_accepted,
            cancel_callback=self._on_cancel)
        self.create_timer(0.02, self._watch)
        self.start_diagnostics(self._status)
        ros_support.log_start(self, 'insertion_controller: ' + ros_support.describe_values(
            self.params, control.ControllerConfig.parameter_names())
            + f'; action {self.get_namespace()}/insert, commands {self.command_pub.topic_name}')
        ros_support.warn_unconnected_inputs(self, ['velocity', 'cutting_force'])

    # -- goals
    def _on_goal(self, request: Insert.Goal) -> GoalResponse:
        goal = control.Goal(request.speed, request.depth, request.max_travel,
                    request.stop_after_punctures, request.max_tip_force, request.timeout)
        config = self.params.config
        reason = control.check_goal(goal, config)
        if not reason and self.command_pub.get_subscription_count() == 0:
            reason = (f'no robot subscribes to {self.command_pub.topic_name} (robot_sim takes '
                      'commands only with profile:=commanded)')
        age = time.monotonic() - self._last_cutting
        if not reason and age > config.estimate_timeout:
            reason = ('no cutting-force estimate within estimate_timeout '
                      f'({config.estimate_timeout:g} s): start the estimators first')
        if reason:
            self.goals['rejected'] += 1
            self.get_logger().warning(f'Insert goal rejected: {reason}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_accepted(self, handle: ServerGoalHandle) -> None:
        if self.active is not None:  # a new goal preempts the running one
            self._end(self.active, control.StopReason.PREEMPTED, 'preempted by a new goal')
            self._finish(self.active)
        request = handle.request
        goal = control.Goal(request.speed, request.depth, request.max_travel,
                    request.stop_after_punctures, request.max_tip_force, request.timeout)
        insertion = control.Insertion(goal, self.params.config, position=self._position,
                              punctures=self._punctures)
        self.active = _Active(handle, insertion, Future())
        self.goals['accepted'] += 1
        self.get_logger().info(f'Insert goal accepted: {goal}')
        handle.execute()

    def _on_cancel(self, handle: ServerGoalHandle) -> CancelResponse:
        active = self.active
        if active is not None and active.handle is handle:
            self._end(active, control.StopReason.CANCELED, 'canceled by the client')
        return CancelResponse.ACCEPT

    async def _execute(self, handle: ServerGoalHandle) -> Insert.Result:
        active = self.active
        assert active is not None and active.handle is handle
        await active.done
        insertion = active.insertion
        stop = insertion.stop
        assert stop is not None
        result = Insert.Result(
            reason=int(stop.reason), message=stop.message,
            stop_position=stop.position, stop_depth=stop.depth, tip_force=stop.tip_force,
            rest_position=insertion.rest_position, time_to_rest=insertion.time_to_rest,
            puncture_count=insertion.punctures)
        if math.isfinite(stop.stamp):
            result.stop_stamp = ns_to_stamp(int(round(stop.stamp * 1e9)))
        self.goals[stop.reason.name.lower()] += 1
        if stop.reason == control.StopReason.CANCELED and handle.is_cancel_requested:
            handle.canceled()
        elif stop.reason in control.COMPLETED:
            handle.succeed()
        else:
            handle.abort()
        self.get_logger().info(
            f'Insert goal ended: {stop.reason.name} ({stop.message}); at rest '
            f'{insertion.rest_position:.5f} m after {insertion.time_to_rest:.3f} s')
        return result

    def _end(self, active: _Active, reason: control.StopReason, message: str) -> None:
        active.insertion.end(reason, message)
        self._command(0.0)

    def _finish(self, active: _Active) -> None:
        if self.active is active:
            self.active = None
            self._publish_status(active.insertion.last_stamp, active.insertion,
                                 InsertionStatus.EVENT_END)
        if not active.done.done():
            active.done.set_result(True)

    # -- estimates
    def _on_velocity(self, data: bytes) -> None:
        token, values = estimate_sample(VELOCITY, data, VelocityEstimate)
        stamp = self.accept('velocity', token)
        self._position, self._velocity = values[_POSITION], values[_VELOCITY]
        active = self.active
        if active is not None and active.insertion.on_velocity(stamp, self._position,
                                                               self._velocity):
            self._finish(active)

    def _on_cutting(self, data: bytes) -> None:
        token, values = estimate_sample(CUTTING, data, CuttingForce)
        stamp = self.accept('cutting_force', token)
        self._last_cutting = time.monotonic()
        self._punctures = int(values[_PUNCTURES])
        active = self.active
        if active is None:
            return
        insertion = active.insertion
        insertion.on_cutting(stamp, values[_TIP_DEPTH], values[_TIP_FORCE], int(values[_PHASE]),
                             self._punctures)
        self._command(insertion.command)
        event = InsertionStatus.EVENT_NONE
        if active.started:
            event, active.started = InsertionStatus.EVENT_START, False
        elif insertion.stop is not None and not active.stop_reported:
            event, active.stop_reported = InsertionStatus.EVENT_STOP, True
            self.get_logger().info(f'stopping: {insertion.stop.message}')
        self._publish_status(insertion.last_stamp, insertion, event)
        active.handle.publish_feedback(Insert.Feedback(
            position=insertion.position, velocity=insertion.velocity, depth=insertion.depth,
            tip_force=insertion.tip_force, phase=insertion.phase,
            puncture_count=insertion.punctures))

    def _publish_status(self, stamp: float, insertion: control.Insertion, event: int) -> None:
        msg = InsertionStatus(active=insertion.running, event=event,
                              reason=int(insertion.stop.reason) if insertion.stop else 0,
                              commanded_velocity=insertion.command,
                              position=insertion.position, velocity=insertion.velocity,
                              depth=insertion.depth, tip_force=insertion.tip_force,
                              puncture_count=insertion.punctures)
        if math.isfinite(stamp):
            msg.header.stamp = ns_to_stamp(int(round(stamp * 1e9)))
        self.status_pub.publish(msg)
        self.published['insertion/status'] += 1

    def _command(self, velocity: float) -> None:
        self._twist.header.stamp = self.get_clock().now().to_msg()
        self._twist.twist.linear.z = velocity
        self.command_pub.publish(self._twist)

    def _watch(self) -> None:
        """Stop a goal whose estimates stopped; end the wait for rest when they did."""
        active = self.active
        if active is None:
            return
        config = self.params.config
        if time.monotonic() - self._last_cutting > config.estimate_timeout:
            if active.insertion.running:
                self.get_logger().warning('stopping: no cutting-force estimate for '
                                          f'{config.estimate_timeout:g} s')
                self._end(active, control.StopReason.ESTIMATES_LOST,
                          f'no cutting-force estimate for {config.estimate_timeout:g} s')
            if time.monotonic() - self._last_cutting > config.rest_timeout:
                self._finish(active)  # nothing will say the needle is at rest

    def _status(self) -> dict[str, object]:
        values: dict[str, object] = {f'goals {name}': n for name, n in sorted(self.goals.items())}
        values['goal running'] = self.active is not None
        return values


#: ``insertion_controller --help`` and the entry point.
help_text, main = diagnostics.node_entry('insertion_controller', __doc__, TOPICS,
                                         control.ControllerConfig, InsertionControllerNode)


if __name__ == '__main__':
    raise SystemExit(main())
