"""Handshape's solver: pure numpy (scipy where needed, imported lazily), never bpy."""
from .kinematics import SEGMENTS, HandPose, capsules, forward_kinematics, segment_length, segment_radius
from .model import (DEFAULT_RIG_FILE, DIGITS, DOF_INDEX, DOF_NAMES, FINGERS, HAND_LENGTH_RANGE, SIDES,
                    HandModel, ModelError, load_model)

__all__ = [
    "DEFAULT_RIG_FILE", "DIGITS", "DOF_INDEX", "DOF_NAMES", "FINGERS", "HAND_LENGTH_RANGE", "SEGMENTS",
    "SIDES", "HandModel", "HandPose", "ModelError", "capsules", "forward_kinematics", "load_model",
    "segment_length", "segment_radius",
]
