"""What an episode file holds: every topic, its schema, and the metadata records.

Every channel uses the ``json`` message encoding with a ``jsonschema`` schema, so any MCAP reader decodes an episode
without dime's code. Where a Foxglove well-known schema fits (images, 2D annotations, transforms) the channel uses it
under its well-known name, so Foxglove shows the camera, the rendered hand, the landmark skeleton on the camera image
and the fingertips in its 3D panel with no set-up. The rest are ``dime.*`` schemas defined here.

All positions are in the wrist frame (see ``dime_cli.hand.model``), metres; quaternions are stored as named
``x, y, z, w`` fields (Foxglove's order; dime's Python API takes MuJoCo's ``w, x, y, z``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

FORMAT_NAME = "dime-episode"
FORMAT_VERSION = 2
"""Bumped when a topic's schema changes incompatibly; readers refuse a newer major version. 2: joint states are
``foxglove.JointStates`` (1: ``dime.JointState`` arrays; still read) and the Foxglove-typed messages carry every
field of Foxglove's schemas."""
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

META_EPISODE = "dime.episode"
"""Metadata record written at the start: task, seed, operator, backend, rates, version, start time."""
META_OUTCOME = "dime.outcome"
"""Metadata record written at the end: status, success, duration, frame counts."""
META_RECOVERY = "dime.recovery"
"""Metadata record a repaired copy carries: what was recovered from which truncated file."""

FINGERS = ("index", "middle", "ring", "thumb")
"""Order of the four fingertips in every array: the hand description's finger order."""


# ---- schema building blocks (written here from the Foxglove schema definitions' field lists) ----
def _num(desc: str) -> dict[str, Any]:
    return {"type": "number", "description": desc}


def _vec3(desc: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "foxglove.Vector3",
        "description": desc,
        "properties": {k: _num(f"{k} (m)") for k in "xyz"},
        "required": list("xyz"),
    }


def _quat(desc: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "foxglove.Quaternion",
        "description": desc,
        "properties": {k: _num(f"{k} component") for k in "xyzw"},
        "required": list("xyzw"),
    }


def _array(items: dict[str, Any], desc: str, n: int | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": items, "description": desc}
    if n is not None:
        out |= {"minItems": n, "maxItems": n}
    return out


_TIME = {
    "type": "object",
    "title": "time",
    "description": "Timestamp (equal to the message's log time)",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_TIME["required"] = ["sec", "nsec"]
_COLOR = {
    "type": "object",
    "title": "foxglove.Color",
    "properties": {k: _num(f"{k} in [0, 1]") for k in "rgba"},
    "required": list("rgba"),
}
_POINT2 = {
    "type": "object",
    "title": "foxglove.Point2",
    "properties": {"x": _num("pixels"), "y": _num("pixels")},
    "required": ["x", "y"],
}
_KEY_VALUES = _array(
    {
        "type": "object",
        "title": "foxglove.KeyValuePair",
        "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
        "required": ["key", "value"],
    },
    "Additional metadata (none)",
)
_FINGERTIPS = {
    "type": "object",
    "properties": {f: _vec3(f"{f} fingertip, wrist frame") for f in FINGERS},
    "required": list(FINGERS),
}


def _schema(title: str, desc: str, props: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "description": desc,
        "type": "object",
        "properties": props,
    }
    if required:
        out["required"] = required
    return out


COMPRESSED_IMAGE = _schema(
    "foxglove.CompressedImage",
    "A compressed image",
    {
        "timestamp": _TIME,
        "frame_id": {"type": "string", "description": "Frame of reference of the image"},
        "data": {"type": "string", "contentEncoding": "base64", "description": "Compressed image data"},
        "format": {"type": "string", "description": "Image format: jpeg"},
    },
    ["timestamp", "frame_id", "data", "format"],
)

_POINTS_FIELDS = ("timestamp", "type", "points", "outline_color", "outline_colors", "fill_color", "thickness")
IMAGE_ANNOTATIONS = _schema(
    "foxglove.ImageAnnotations",
    "Annotations drawn over an image",
    {
        "timestamp": _TIME,
        "circles": _array({"type": "object", "title": "foxglove.CircleAnnotation"}, "Circle annotations (none)"),
        "texts": _array({"type": "object", "title": "foxglove.TextAnnotation"}, "Text annotations (none)"),
        "points": _array(
            {
                "type": "object",
                "title": "foxglove.PointsAnnotation",
                "properties": {
                    "timestamp": _TIME,
                    "type": {"type": "integer", "description": "1 POINTS, 2 LINE_LOOP, 3 LINE_STRIP, 4 LINE_LIST"},
                    "points": _array(_POINT2, "Points in image pixels"),
                    "outline_color": _COLOR,
                    "outline_colors": _array(_COLOR, "Per-point or per-segment colours (none: outline_color)"),
                    "fill_color": _COLOR,
                    "thickness": _num("Stroke thickness in pixels"),
                    "metadata": _KEY_VALUES,
                },
                "required": [*_POINTS_FIELDS, "metadata"],
            },
            "Points annotations",
        ),
        "metadata": _KEY_VALUES,
    },
    ["circles", "points", "texts", "metadata"],
)

FRAME_TRANSFORMS = _schema(
    "foxglove.FrameTransforms",
    "Transforms between reference frames",
    {
        "transforms": _array(
            {
                "type": "object",
                "title": "foxglove.FrameTransform",
                "properties": {
                    "timestamp": _TIME,
                    "parent_frame_id": {"type": "string"},
                    "child_frame_id": {"type": "string"},
                    "translation": _vec3("Translation of the child frame in the parent frame"),
                    "rotation": _quat("Rotation of the child frame in the parent frame"),
                },
                "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
            },
            "Transforms",
        ),
    },
    ["transforms"],
)

_LM21 = _array(_array(_num("coordinate"), "x, y, z", 3), "21 landmarks in MediaPipe order")
HAND_LANDMARKS = _schema(
    "dime.HandLandmarks",
    "The operator's hand as the keypoint model saw it",
    {
        "detected": {"type": "boolean", "description": "False when no hand was found (then the arrays are empty)"},
        "image": _LM21 | {"description": "x, y normalized to image width/height (x right, y down), z relative depth"},
        "world": _LM21 | {"description": "MediaPipe world landmarks (m), or empty when unknown"},
        "presence": _num("Hand presence score in [0, 1]"),
        "handedness": _num("Score that this is a right hand, in [0, 1]"),
    },
    ["detected", "image", "world"],
)

FINGERTIP_TARGETS = _schema(
    "dime.FingertipTargets",
    "Retargeted fingertip targets: the action (wrist frame, m)",
    {"frame_id": {"type": "string", "const": "wrist"}, **_FINGERTIPS["properties"]},
    ["frame_id", *FINGERS],
)

FINGERTIPS = _schema(
    "dime.Fingertips",
    "Measured fingertip positions (forward kinematics, wrist frame, m)",
    {"frame_id": {"type": "string", "const": "wrist"}, **_FINGERTIPS["properties"]},
    ["frame_id", *FINGERS],
)

JOINT_STATES_SCHEMA = _schema(
    "foxglove.JointStates",
    "One joint-state sample at the control rate, joints in command order (also in the channel's joint_names)",
    {
        "timestamp": _TIME,
        "joints": _array(
            {
                "type": "object",
                "title": "foxglove.JointState",
                "properties": {
                    "name": {"type": "string", "description": "Joint name"},
                    "position": _num("Joint position (rad)"),
                    "velocity": _num("Joint velocity (rad/s)"),
                    "effort": _num("Applied joint torque (N m)"),
                },
                "required": ["name", "position", "velocity", "effort"],
            },
            "Joint states",
        ),
    },
    ["timestamp", "joints"],
)

OBJECT_POSE = _schema(
    "dime.ObjectPose",
    "The task object's pose in the wrist frame",
    {
        "frame_id": {"type": "string", "const": "wrist"},
        "pose": {
            "type": "object",
            "title": "foxglove.Pose",
            "properties": {
                "position": _vec3(
                    "The task's object point (m): the state's object part (spin: the marked prong's tip)"
                ),
                "orientation": _quat("Object orientation"),
            },
            "required": ["position", "orientation"],
        },
        "angle": {"type": ["number", "null"], "description": "Knob angle (rad, accumulated) for spin; null otherwise"},
    },
    ["frame_id", "pose"],
)

TASK_STATUS = _schema(
    "dime.TaskStatus",
    "Task progress: reward terms, success and drop predicates",
    {
        "reward": _num("Total dense reward"),
        "terms": {
            "type": "object",
            "additionalProperties": {"type": "number"},
            "description": "Named reward terms (already scaled)",
        },
        "success": {"type": "boolean"},
        "dropped": {"type": "boolean"},
    },
    ["success", "dropped"],
)

TRANSITION = _schema(
    "dime.Transition",
    "A 5 Hz demonstration sample: the paper's (state, action)",
    {
        "index": {"type": "integer", "description": "Index in the unfiltered 5 Hz stream"},
        "state": _array(
            _num("m"), "15-d: 4 measured fingertips (index, middle, ring, thumb; x, y, z) + object position", 15
        ),
        "action": _array(_num("m"), "12-d: the 4 fingertip targets (x, y, z), wrist frame", 12),
        "kept": {"type": "boolean", "description": "Whether the 2 cm filter kept this sample"},
        "displacement": _num("Summed fingertip displacement since the last kept sample (m)"),
        "object_quat_wxyz": _array(_num("component"), "Object orientation, w x y z", 4),
        "object_angle": {"type": ["number", "null"], "description": "Knob angle (rad) for spin, else null"},
        "robot_image_time": {
            "type": ["integer", "null"],
            "description": "Log time (ns) of the latest /robot/image message, or null",
        },
    },
    ["index", "state", "action", "kept"],
)


@dataclass(frozen=True)
class Topic:
    """One channel of an episode file."""

    name: str
    """Topic name."""
    schema: dict[str, Any]
    """Its JSON Schema; ``schema["title"]`` is the MCAP schema name."""
    rate: str
    """Nominal rate, in words, for the docs."""

    @property
    def schema_name(self) -> str:
        """The MCAP schema name (a Foxglove well-known name or ``dime.*``)."""
        return str(self.schema["title"])

    def schema_bytes(self) -> bytes:
        """The schema as stored in the file."""
        return json.dumps(self.schema, separators=(",", ":"), sort_keys=True).encode()


CAMERA = "/operator/camera"
LANDMARKS = "/operator/landmarks"
LANDMARKS_OVERLAY = "/operator/landmarks_overlay"
TARGETS = "/action/fingertip_targets"
JOINT_STATES = "/hand/joint_states"
TIPS = "/hand/fingertips"
OBJECT = "/object/pose"
STATUS = "/task/status"
ROBOT_IMAGE = "/robot/image"
TF = "/tf"
TRANSITIONS = "/demo/transitions"
TRANSITIONS_RAW = "/demo/transitions_raw"

TOPICS: dict[str, Topic] = {
    t.name: t
    for t in (
        Topic(CAMERA, COMPRESSED_IMAGE, "camera rate (~30 Hz)"),
        Topic(LANDMARKS, HAND_LANDMARKS, "camera rate"),
        Topic(LANDMARKS_OVERLAY, IMAGE_ANNOTATIONS, "camera rate (drawn over /operator/camera)"),
        Topic(TARGETS, FINGERTIP_TARGETS, "camera rate"),
        Topic(JOINT_STATES, JOINT_STATES_SCHEMA, "control rate (300 Hz)"),
        Topic(TIPS, FINGERTIPS, "as logged (camera or control rate)"),
        Topic(OBJECT, OBJECT_POSE, "as logged"),
        Topic(STATUS, TASK_STATUS, "as logged"),
        Topic(ROBOT_IMAGE, COMPRESSED_IMAGE, "as logged (the paper: 5 Hz)"),
        Topic(TF, FRAME_TRANSFORMS, "<= 30 Hz (wrist -> fingertips, targets, object)"),
        Topic(TRANSITIONS, TRANSITION, "5 Hz, after the 2 cm filter"),
        Topic(TRANSITIONS_RAW, TRANSITION, "5 Hz, unfiltered"),
    )
}
"""Every topic an episode may hold, in channel-registration order."""

OLDER_SCHEMA_NAMES: dict[str, tuple[str, ...]] = {JOINT_STATES: ("dime.JointState",)}
"""Schema names a topic had in older format versions, which the reader still accepts."""

EPISODE_KEYS = {
    "format": "always 'dime-episode'",
    "format_version": "schema version of the file (integer)",
    "task": "task name (rotate, flip, spin)",
    "task_options": "the task's whole config as JSON (every field, defaults included)",
    "seed": "seed of the task's reset ('' when unknown)",
    "operator": "human or scripted",
    "calibration": "calibration profile name ('' when none)",
    "calibration_attachment": "name of the attachment holding the profile file ('' when none)",
    "backend": "mujoco or can",
    "hand": "hand description (allegro_right, ...)",
    "joint_names": "JSON list of joint names, command order",
    "camera_hz": "nominal camera rate",
    "control_hz": "control-loop rate",
    "transition_hz": "rate of the demonstration transitions (the paper: 5)",
    "filter_threshold_m": "2 cm filter threshold (m)",
    "software_version": "dime_cli.__version__ of the writer",
    "start_time": "ISO 8601 UTC start time",
    "start_time_ns": "log time (ns) of the episode start: a message at t s into the episode has log time "
    "start_time_ns + t * 1e9",
    "clock_origin_s": "backend time (s) at the episode start (simulated time for MuJoCo, monotonic for CAN)",
    "source": "frame source (camera index, video, landmark file) or policy",
    "retargeter": "retargeter used",
    "robot_image_quality": "render look of /robot/image: full (shadows, reflection, multisampling), smooth "
    "(multisampling only) or flat (none); "
    "absent in episodes from before the key, whose images have the full look; '' when the episode has no images",
}
"""Keys of the ``dime.episode`` metadata record (all values are strings, as MCAP requires)."""

OUTCOME_KEYS = {
    "status": "success, timeout, operator, dropped, error or closed",
    "success": "true or false",
    "duration_s": "seconds between the first and the last message",
    "frames_raw": "5 Hz transitions before the 2 cm filter",
    "frames_kept": "transitions after the filter",
    "messages": "messages written",
    "dropped_messages": "messages dropped because the write queue was full (0 in a healthy recording)",
    "end_time": "ISO 8601 UTC end time",
}
"""Keys of the ``dime.outcome`` metadata record; any extra key of the outcome dict is stored too (JSON)."""
