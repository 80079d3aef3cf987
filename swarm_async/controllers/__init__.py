"""Controller plug-ins (docs/api.md#controller-plug-ins): the protocol a UAV's controller
implements, the registry that names them (``[controller] kind``) and the shipped baseline.

The paper's VTG-DMPC (swarm_async.controller) is the default, ``vtg_dmpc``.
"""

from swarm_async.controllers.protocol import (
    ControlInput,
    ControlOutput,
    Controller,
    ControllerFactory,
    ControllerSetup,
    NeighbourView,
    TargetView,
)
from swarm_async.controllers.registry import (
    DEFAULT_CONTROLLER,
    ENTRY_POINT_GROUP,
    UnknownControllerError,
    check_controller,
    controller_names,
    controller_problems,
    make_controller,
    register_controller,
    unregister_controller,
)

__all__ = [
    "DEFAULT_CONTROLLER",
    "ENTRY_POINT_GROUP",
    "ControlInput",
    "ControlOutput",
    "Controller",
    "ControllerFactory",
    "ControllerSetup",
    "NeighbourView",
    "TargetView",
    "UnknownControllerError",
    "check_controller",
    "controller_names",
    "controller_problems",
    "make_controller",
    "register_controller",
    "unregister_controller",
]
