"""Central HVAC controllers: the plug-in interface and its implementations."""
from thermalsim.control.base import Controller, ControllerContext, Decision, Observation
from thermalsim.control.registry import CONTROLLERS, make_controller

__all__ = ["Controller", "ControllerContext", "Decision", "Observation", "CONTROLLERS", "make_controller"]
