"""The managed (lifecycle) BiA*-MS planner node (console script ``managed_planner``).

Same node name (``planner``), parameters, topics, service and diagnostics as the
``planner`` executable (:mod:`.planner_node`); both run the one code path of
:class:`~.planner_node.PlannerWiring`. Built on ``rclpy.lifecycle`` with the standard
lifecycle services (``planner/change_state``, ``planner/get_state``, ...), so Nav2's
lifecycle manager can drive it like planner_server:

* starts **unconfigured**: parameters are declared, nothing else (``/diagnostics``
  exists, so a failed transition can be reported);
* ``configure``: reads and validates the parameters (through
  :meth:`PlannerConfig.validate`); invalid ones make it fail with a log line and
  ERROR diagnostics, and the node stays unconfigured. On success the publishers
  (lifecycle publishers), subscriptions and ``plan_path`` exist; maps are accepted;
* ``activate``: plans and publishes;
* ``deactivate``: cancels the plan in progress and stops planning; a goal or
  ``plan_path`` call while not active gets a log line, an empty plan and ERROR
  diagnostics with the status ``inactive``;
* ``cleanup``: drops the interfaces, the map, the start and the planner's caches;
* ``shutdown`` from any state: stops the worker thread and drops everything.

A transition that is not valid in the current state (e.g. ``activate`` while
unconfigured) is refused (``success: false``) with a log line and diagnostics;
rclpy itself would raise out of the service callback and stop the executor.

There is no bond here: with Nav2's ``lifecycle_manager`` set ``bond_timeout: 0.0``
(Jazzy; ``bond_disable`` where it exists) for this node.
"""
from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.srv import ChangeState
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from biastar_ms_ros.ros.entry import GIL_SWITCH_INTERVAL_S, run_main
from biastar_ms_ros.ros.parameters import declare_parameters
from biastar_ms_ros.ros.planner_node import (PlannerAccessors, PlannerWiring, checked_config,
                                             make_executor)

_SUCCESS, _FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
_OK, _ERROR = DiagnosticStatus.OK, DiagnosticStatus.ERROR


class ManagedPlannerNode(PlannerAccessors, LifecycleNode):
    """The planner as a managed node; see the module docstring for the transitions."""

    def __init__(self, node_name: str = "planner", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        declare_parameters(self)
        self.wiring = PlannerWiring(self)
        svc = self._service_change_state  # rclpy's own ChangeState service
        svc.callback = self._guard_change_state(svc.callback)
        self.get_logger().info("BiA*-MS managed planner created (unconfigured)")

    @property
    def state(self) -> str:
        """The lifecycle state label (``unconfigured``, ``inactive``, ``active``, ...)."""
        return self._state_machine.current_state[1]

    # ------------------------------------------------------------ transitions
    def _lifecycle(self, transition: str, level: bytes, status: str, message: str) -> None:
        self.wiring.diagnose("lifecycle", level, status, message, dict(transition=transition,
                                                                        state=self.state))

    def _guard_change_state(self, change_state):
        """Wrap rclpy's ChangeState callback: a transition not valid in the current state
        is refused with a log line and diagnostics instead of an exception."""
        def guarded(request: ChangeState.Request, response: ChangeState.Response):
            try:
                return change_state(request, response)
            except Exception as exc:
                t = request.transition
                what = t.label or str(t.id)
                msg = (f"transition '{what}' refused in state '{self.state}': "
                       f"{type(exc).__name__}: {exc}")
                self.get_logger().error(msg)
                self._lifecycle(what, _ERROR, "bad_transition", msg)
                response.success = False
                return response
        return guarded

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            cfg = checked_config(self)
            self.wiring.configure(cfg)
        except ValueError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            self._lifecycle("configure", _ERROR, "invalid_input", f"configure failed: {exc}")
            return _FAILURE
        self.wiring.create_interfaces(self.create_lifecycle_publisher,
                                      self.destroy_lifecycle_publisher)
        self.wiring.state_label = "inactive"
        self.get_logger().info("configured: " + self.wiring.ready_message())
        self._lifecycle("configure", _OK, "ok", "configured")
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)  # enables the lifecycle publishers
        self.wiring.active, self.wiring.state_label = True, "active"
        self.get_logger().info("activated: planning")
        self._lifecycle("activate", _OK, "ok", "active")
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.wiring.state_label = "inactive"
        self.wiring.deactivate()
        self.get_logger().info("deactivated: not planning")
        self._lifecycle("deactivate", _OK, "ok", "inactive")
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.wiring.cleanup()
        self.wiring.state_label = "unconfigured"
        self.get_logger().info("cleaned up: map and caches dropped")
        self._lifecycle("cleanup", _OK, "ok", "unconfigured")
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.wiring.cleanup()
        self.wiring.shutdown()
        self.wiring.state_label = "finalized"
        self.get_logger().info(f"shut down from '{state.label}'")
        self._lifecycle("shutdown", _OK, "ok", "finalized")
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.wiring.cleanup()
        self.wiring.state_label = "unconfigured"
        self.get_logger().error(f"error in '{state.label}': back to unconfigured")
        return _SUCCESS

    def destroy_node(self) -> None:
        self.wiring.shutdown()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """``ros2 run biastar_ms_ros managed_planner [--ros-args ...]``."""
    return run_main(args, "managed_planner", "BiA*-MS global planner as a managed (lifecycle) "
                    "node: starts unconfigured; drive it with planner/change_state (e.g. Nav2's "
                    "lifecycle_manager with bond_timeout: 0.0). Parameters: see "
                    "config/planner.yaml", ManagedPlannerNode, make_executor,
                    (ValueError, ParameterException), switch_interval_s=GIL_SWITCH_INTERVAL_S,
                    warm=True)


__all__ = ["ManagedPlannerNode", "main"]


if __name__ == "__main__":
    raise SystemExit(main())
