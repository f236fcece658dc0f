"""Writes the interop fixtures of tests/fixtures.rs with the official Python MCAP writers.

    bash tests/python/setup.sh && .venv/bin/python tests/python/make_fixtures.py [OUT_DIR]

OUT_DIR defaults to tests/fixtures. Everything is deterministic (fixed times and values, no clock,
no randomness), so running it again reproduces the committed files byte for byte with the pinned
packages of tests/python/requirements.txt. Files written:

  ros2.mcap                         mcap_ros2.writer.Writer (CDR, ros2msg definitions as rosbag2
                                    concatenates them), zstd chunks
  ros2_lz4.mcap                     the same messages, lz4 chunks
  foxglove_protobuf.mcap            mcap_protobuf.writer.Writer + foxglove_schemas_protobuf, zstd chunks
  ros1.mcap                         the same content as ROS 1, laid out as `mcap convert` turns a rosbag
                                    into MCAP: messages serialised by rosbags (ROS1_NOETIC typestore),
                                    `ros1msg` schemas holding rosbags' full definitions, one schema per
                                    topic, `ros1` channels with the connection header as metadata;
                                    mcap.writer.Writer, zstd chunks
  json.mcap                         mcap.writer.Writer, jsonschema schemas, json messages, zstd chunks
  json_unchunked.mcap               the same messages, no chunks (so no message indexes)
  expected.json                     per file and topic, the values written, in log-time order

Each file also has channels outside the recording profile (an unknown schema, and in json.mcap a
channel without a schema) that a reader must list and skip; expected.json names them under
"skipped" with their message counts.
"""

import base64
import hashlib
import io
import json
import math
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from mcap_protobuf.writer import Writer as ProtobufWriter
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.typesys import Stores, get_typestore

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.timestamp_pb2 import Timestamp

T0 = 1_700_000_000_000_000_000  # first log time, ns
PERIOD = 50_000_000  # 20 Hz
CAPTURE_LAG = 2_345_678  # header stamps precede log times by this much
FRAMES = 4
CAMERA_FRAME = "endoscope_optical"
WIDTH, HEIGHT = 64, 48  # compressed endoscope frames
RAW_W, RAW_H = 16, 12  # raw frames (kept tiny)

TOPIC_COMPRESSED = "/endoscope/image/compressed"
TOPIC_RAW = "/endoscope/image"
TOPIC_CONFIDENCE = "/annotations/confidence"
TOPIC_JOINTS_LEFT = "/robot/left/joint_states"
TOPIC_JOINTS_RIGHT = "/robot/right/joint_states"
TOPIC_TIP_LEFT = "/robot/left/tip"
TOPIC_TIP_RIGHT = "/robot/right/tip"
TOPIC_CAMERA = "/endoscope/camera_info"
TOPIC_ANNOTATION = "/annotations/dissection"


# ---------------------------------------------------------------------------------------------
# Deterministic content, independent of the encoding
# ---------------------------------------------------------------------------------------------


def log_time(frame, slot):
    """Log time of a channel's `frame`-th message; `slot` staggers channels within a period."""
    return T0 + frame * PERIOD + slot * 1_000_000


def gradient_rgb(frame, width, height):
    x = np.arange(width, dtype=np.uint32)[None, :]
    y = np.arange(height, dtype=np.uint32)[:, None]
    r = (x * 255 // max(width - 1, 1) + 40 * frame) % 256 + 0 * y
    g = y * 255 // max(height - 1, 1) + 0 * x
    b = ((x + y) * 3 + 17 * frame) % 256
    return np.stack([r, g, b], axis=-1).astype(np.uint8)


def jpeg(frame):
    out = io.BytesIO()
    Image.fromarray(gradient_rgb(frame, WIDTH, HEIGHT), "RGB").save(out, format="JPEG", quality=85)
    return out.getvalue()


def png(frame):
    out = io.BytesIO()
    Image.fromarray(gradient_rgb(frame, WIDTH // 2, HEIGHT // 2), "RGB").save(out, format="PNG")
    return out.getvalue()


def png_mono(frame):
    out = io.BytesIO()
    Image.fromarray(gradient_rgb(frame, RAW_W, RAW_H)[..., 0], "L").save(out, format="PNG")
    return out.getvalue()


def raw(frame, encoding, pad=0):
    """A raw image: (width, height, encoding, step, data); `pad` bytes of row padding."""
    rgb = gradient_rgb(frame, RAW_W, RAW_H)
    if encoding == "rgb8":
        px = rgb
    elif encoding in ("bgr8", "8UC3"):
        px = rgb[..., ::-1]
    elif encoding == "rgba8":
        px = np.concatenate([rgb, np.full((RAW_H, RAW_W, 1), 200, np.uint8)], axis=-1)
    elif encoding in ("bgra8", "8UC4"):
        px = np.concatenate([rgb[..., ::-1], np.full((RAW_H, RAW_W, 1), 255, np.uint8)], axis=-1)
    elif encoding in ("mono8", "8UC1"):
        px = rgb[..., 0:1]
    else:
        raise ValueError(encoding)
    rows = px.reshape(RAW_H, -1)
    step = rows.shape[1] + pad
    padded = np.zeros((RAW_H, step), np.uint8)
    padded[:, : rows.shape[1]] = rows
    padded[:, rows.shape[1] :] = 0xEE
    return RAW_W, RAW_H, encoding, step, padded.tobytes()


JOINT_NAMES = {
    "left": ["left_shoulder_yaw", "left_shoulder_pitch", "left_insertion", "left_wrist_roll", "left_grip"],
    "right": ["right_shoulder_yaw", "right_shoulder_pitch", "right_insertion", "right_wrist_roll", "right_grip"],
}


def joints(arm, frame):
    """(names, position, velocity, effort); the right arm reports positions only."""
    sign = 1.0 if arm == "left" else -1.0
    t = frame * PERIOD * 1e-9
    position = [
        sign * (0.1 + 0.05 * math.sin(1.3 * t)),
        -0.2 + 0.03 * math.cos(0.7 * t + sign),
        0.0315 + 0.0021 * frame,  # metres (prismatic)
        sign * math.pi / 7 + 0.01 * frame,
        0.25 if frame % 2 else 0.0,
    ]
    if arm == "right":
        return JOINT_NAMES[arm], position, [], []
    velocity = [0.065 * math.cos(1.3 * t), -0.021 * math.sin(0.7 * t + 1.0), 0.042, 0.2, 0.0]
    effort = [1.5 - 0.1 * frame, 0.75, -2.0e-3, 1e-6 * frame, 0.0]
    return JOINT_NAMES[arm], position, velocity, effort


def tip(arm, frame):
    """(position_m, orientation_xyzw); frame 0 of the left arm is the identity orientation at the
    optical centre (all-default fields in protobuf)."""
    if arm == "left" and frame == 0:
        return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]
    sign = 1.0 if arm == "left" else -1.0
    angle = 0.3 * frame + (0.0 if arm == "left" else 0.9)
    axis = [1 / math.sqrt(3), sign / math.sqrt(3), 1 / math.sqrt(3)]
    s = math.sin(angle / 2)
    position = [sign * (0.004 + 0.0005 * frame), 0.0012 - 0.0003 * frame, 0.035 + 0.001 * frame]
    return position, [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2)]


def camera(frame):
    fx, fy, cx, cy = 55.5, 55.25, 31.75, 23.5
    return {
        "width": WIDTH,
        "height": HEIGHT,
        "distortion_model": "plumb_bob",
        "D": [-0.251, 0.0712, 1.2e-4, -3.5e-4, 0.0] if frame != 1 else [-0.25, 0.07, 0.0, 0.0, 0.0],
        "K": [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        "P": [fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }


def annotation(frame, image_log_time):
    dx = 1.5 * frame
    value = {
        "image_timestamp_ns": image_log_time,
        "image_width": WIDTH,
        "image_height": HEIGHT,
        "trajectories": [[[10.5 + dx, 12.25], [20.125 + dx, 18.0], [30.0 + dx, 22.75]]],
        "safety_margins": [[[5.0, 5.0], [58.5, 5.0], [58.5, 42.0], [5.0, 42.0]]],
    }
    if frame == 1:  # a second trajectory, and no clip (the field is optional)
        value["trajectories"].append([[40.0, 40.0], [50.5, 30.25]])
    else:
        value["clip"] = "video_050744/clip_%04d" % (12 + frame)
    return value


# ---------------------------------------------------------------------------------------------
# Expected values (what tests/fixtures.rs compares the decoded messages with)
# ---------------------------------------------------------------------------------------------


def digest(data):
    return {"bytes": len(data), "sha256": hashlib.sha256(bytes(data)).hexdigest()}


def exp_compressed(lt, stamp, frame_id, fmt, data, size):
    return {"log_time_ns": lt, "stamp_ns": stamp, "frame_id": frame_id, "format": fmt,
            "pixels": {"width": size[0], "height": size[1]}, **digest(data)}


def exp_raw(lt, stamp, frame_id, image):
    w, h, enc, step, data = image
    return {"log_time_ns": lt, "stamp_ns": stamp, "frame_id": frame_id, "width": w, "height": h,
            "encoding": enc, "step": step, **digest(data)}


def exp_joints(lt, stamp, frame_id, name, position, velocity, effort):
    return {"log_time_ns": lt, "stamp_ns": stamp, "frame_id": frame_id, "name": name,
            "position": position, "velocity": velocity, "effort": effort}


def exp_tip(lt, stamp, frame_id, position, orientation):
    return {"log_time_ns": lt, "stamp_ns": stamp, "frame_id": frame_id, "position": position,
            "orientation": orientation}


def exp_camera(lt, stamp, frame_id, cam):
    return {"log_time_ns": lt, "stamp_ns": stamp, "frame_id": frame_id, **cam}


def exp_annotation(lt, value):
    return {"log_time_ns": lt, **value, "clip": value.get("clip")}


class Expected:
    """Collects one file's expectations: topics with schema, kind and messages; skipped channels."""

    def __init__(self, profile, layout):
        self.value = {"profile": profile, **layout, "topics": {}, "skipped": {}}

    def add(self, topic, schema, encoding, kind, message):
        entry = self.value["topics"].setdefault(
            topic, {"schema": schema, "message_encoding": encoding, "kind": kind, "messages": []})
        entry["messages"].append(message)

    def skip(self, topic, schema):
        entry = self.value["skipped"].setdefault(topic, {"schema": schema, "messages": 0})
        entry["messages"] += 1

    def done(self):
        for entry in self.value["topics"].values():
            entry["messages"].sort(key=lambda m: m["log_time_ns"])
        return self.value


# ---------------------------------------------------------------------------------------------
# ros2: mcap_ros2 writer, CDR
# ---------------------------------------------------------------------------------------------

SEPARATOR = "=" * 80 + "\n"

MSGDEF_TIME = """\
# This message communicates ROS Time defined here:
# design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
"""

MSGDEF_HEADER = """\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"""

MSGDEF_COMPRESSED_IMAGE = """\
# This message contains a compressed image.

std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera
                             # origin of frame should be optical center of cameara
                             # +x should point to the right in the image
                             # +y should point down in the image
                             # +z should point into to plane of the image

string format                # Specifies the format of the data
                             #   Acceptable values:
                             #     jpeg, png, tiff

uint8[] data                 # Compressed image buffer
"""

MSGDEF_IMAGE = """\
# This message contains an uncompressed image
# (0, 0) is at top-left corner of image

std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera
                             # origin of frame should be optical center of cameara
                             # +x should point to the right in the image
                             # +y should point down in the image
                             # +z should point into to plane of the image
                             # If the frame_id here and the frame_id of the CameraInfo
                             # message associated with the image conflict
                             # the behavior is undefined

uint32 height                # image height, that is, number of rows
uint32 width                 # image width, that is, number of columns

# The legal values for encoding are in file include/sensor_msgs/image_encodings.hpp
# If you want to standardize a new string format, join
# ros-users@lists.ros.org and send an email proposing a new encoding.

string encoding       # Encoding of pixels -- channel meaning, ordering, size
                      # taken from the list of strings in include/sensor_msgs/image_encodings.hpp

uint8 is_bigendian    # is this data bigendian?
uint32 step           # Full row length in bytes
uint8[] data          # actual matrix data, size is (step * rows)
"""

MSGDEF_JOINT_STATE = """\
# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
"""

MSGDEF_POSE_STAMPED = """\
# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
"""

MSGDEF_POSE = """\
# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
"""

MSGDEF_POINT = """\
# This contains the position of a point in free space
float64 x
float64 y
float64 z
"""

MSGDEF_QUATERNION = """\
# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""

MSGDEF_CAMERA_INFO = """\
# This message defines meta information for a camera. It should be in a
# camera namespace on topic "camera_info" and accompanied by up to five
# image topics named:
#
#   image_raw - raw data from the camera driver, possibly Bayer encoded
#   image            - monochrome, distorted
#   image_color      - color, distorted
#   image_rect       - monochrome, rectified
#   image_rect_color - color, rectified

#######################################################################
#                     Image acquisition info                          #
#######################################################################

# Time of image acquisition, camera coordinate frame ID
std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera

#######################################################################
#                      Calibration Parameters                         #
#######################################################################

uint32 height
uint32 width

# The distortion model used. Supported models are listed in
# sensor_msgs/distortion_models.hpp. For most cameras, "plumb_bob" - a
# simple model of radial and tangential distortion - is sufficent.
string distortion_model

# The distortion parameters, size depending on the distortion model.
# For "plumb_bob", the 5 parameters are: (k1, k2, t1, t2, k3).
float64[] d

# Intrinsic camera matrix for the raw (distorted) images.
#     [fx  0 cx]
# K = [ 0 fy cy]
#     [ 0  0  1]
float64[9]  k # 3x3 row-major matrix

# Rectification matrix (stereo cameras only)
float64[9]  r # 3x3 row-major matrix

# Projection/camera matrix
#     [fx'  0  cx' Tx]
# P = [ 0  fy' cy' Ty]
#     [ 0   0   1   0]
float64[12] p # 3x4 row-major matrix

#######################################################################
#                      Operational Parameters                         #
#######################################################################

# Binning refers here to any camera setting which combines rectangular
#  neighborhoods of pixels into larger "super-pixels."
uint32 binning_x
uint32 binning_y

# Region of interest (subwindow of full camera resolution), given in
#  full resolution (unbinned) image coordinates.
RegionOfInterest roi
"""

MSGDEF_ROI = """\
# This message is used to specify a region of interest within an image.

uint32 x_offset  # Leftmost pixel of the ROI
                 # (0 if the ROI includes the left edge of the image)
uint32 y_offset  # Topmost pixel of the ROI
                 # (0 if the ROI includes the top edge of the image)
uint32 height    # Height of ROI
uint32 width     # Width of ROI

# True if a distinct rectified ROI should be calculated from the "raw"
# ROI in this message. Typically this should be False if the full image
# is captured (ROI not used), and True if a subwindow is captured (ROI
# used).
bool do_rectify
"""

MSGDEF_LOG = """\
##
## Severity levels
##
byte DEBUG=10 #debug level
byte INFO=20  #general level
byte WARN=30  #warning level
byte ERROR=40 #error level
byte FATAL=50 #fatal/critical level

##
## Fields
##

# Timestamp when this message was generated by the node.
builtin_interfaces/Time stamp

# Corresponding log level, see above definitions.
uint8 level

# The name representing the logger this message came from.
string name

# The full log message.
string msg

# The file the message came from.
string file

# The function the message came from.
string function

# The line in the file the message came from.
uint32 line
"""


def rosbag2_msgdef(body, deps):
    """The definition text as rosbag2 stores it: the type's own text, then each dependency after a
    separator line and `MSG: pkg/Type`."""
    text = body
    for name, dep in deps:
        text += "\n" + SEPARATOR + "MSG: " + name + "\n" + dep
    return text


HEADER_DEPS = [("std_msgs/Header", MSGDEF_HEADER), ("builtin_interfaces/Time", MSGDEF_TIME)]


def ros_header(stamp, frame_id):
    return {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}, "frame_id": frame_id}


def write_ros2(path, compression, layout):
    exp = Expected("ros2", layout)
    with open(path, "wb") as f:
        w = Ros2Writer(f, compression=compression)
        s_compressed = w.register_msgdef(
            "sensor_msgs/msg/CompressedImage", rosbag2_msgdef(MSGDEF_COMPRESSED_IMAGE, HEADER_DEPS))
        s_image = w.register_msgdef("sensor_msgs/msg/Image", rosbag2_msgdef(MSGDEF_IMAGE, HEADER_DEPS))
        s_joints = w.register_msgdef(
            "sensor_msgs/msg/JointState", rosbag2_msgdef(MSGDEF_JOINT_STATE, HEADER_DEPS))
        s_pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", rosbag2_msgdef(
            MSGDEF_POSE_STAMPED, HEADER_DEPS + [("geometry_msgs/Pose", MSGDEF_POSE),
                                                ("geometry_msgs/Point", MSGDEF_POINT),
                                                ("geometry_msgs/Quaternion", MSGDEF_QUATERNION)]))
        s_camera = w.register_msgdef("sensor_msgs/msg/CameraInfo", rosbag2_msgdef(
            MSGDEF_CAMERA_INFO, HEADER_DEPS + [("sensor_msgs/RegionOfInterest", MSGDEF_ROI)]))
        s_log = w.register_msgdef("rcl_interfaces/msg/Log", rosbag2_msgdef(
            MSGDEF_LOG, [("builtin_interfaces/Time", MSGDEF_TIME)]))

        raw_encodings = ["rgb8", "bgr8", "mono8", "8UC3"]
        for frame in range(FRAMES):
            def put(topic, schema, kind, message, expected, slot):
                lt = log_time(frame, slot)
                w.write_message(topic, schema, message, log_time=lt, publish_time=lt, sequence=frame)
                exp.add(topic, schema.name, "cdr", kind, expected(lt))

            lt = log_time(frame, 0)
            stamp = lt - CAPTURE_LAG
            data = jpeg(frame)
            put(TOPIC_COMPRESSED, s_compressed, "CompressedImage",
                {"header": ros_header(stamp, CAMERA_FRAME), "format": "jpeg", "data": data},
                lambda lt: exp_compressed(lt, stamp, CAMERA_FRAME, "jpeg", data, (WIDTH, HEIGHT)), 0)

            lt = log_time(frame, 1)
            stamp = lt - CAPTURE_LAG
            image = raw(frame, raw_encodings[frame])
            put(TOPIC_RAW, s_image, "RawImage",
                {"header": ros_header(stamp, CAMERA_FRAME), "height": image[1], "width": image[0],
                 "encoding": image[2], "is_bigendian": 0, "step": image[3], "data": image[4]},
                lambda lt: exp_raw(lt, stamp, CAMERA_FRAME, image), 1)

            if frame < 3:  # a mono8 confidence map with padded rows
                lt = log_time(frame, 2)
                stamp = lt - CAPTURE_LAG
                conf = raw(frame, "mono8", pad=4)
                put(TOPIC_CONFIDENCE, s_image, "RawImage",
                    {"header": ros_header(stamp, CAMERA_FRAME), "height": conf[1], "width": conf[0],
                     "encoding": conf[2], "is_bigendian": 0, "step": conf[3], "data": conf[4]},
                    lambda lt: exp_raw(lt, stamp, CAMERA_FRAME, conf), 2)

            for arm, topic, slot in [("left", TOPIC_JOINTS_LEFT, 3), ("right", TOPIC_JOINTS_RIGHT, 4)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                name, pos, vel, eff = joints(arm, frame)
                msg = {"header": ros_header(stamp, ""), "name": name, "position": pos}
                if vel:  # the right arm omits velocity and effort: the writer leaves them empty
                    msg["velocity"], msg["effort"] = vel, eff
                put(topic, s_joints, "JointState", msg,
                    lambda lt: exp_joints(lt, stamp, "", name, pos, vel, eff), slot)

            for arm, topic, slot in [("left", TOPIC_TIP_LEFT, 5), ("right", TOPIC_TIP_RIGHT, 6)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                p, q = tip(arm, frame)
                put(topic, s_pose, "TipPose",
                    {"header": ros_header(stamp, CAMERA_FRAME),
                     "pose": {"position": dict(zip("xyz", p)), "orientation": dict(zip("xyzw", q))}},
                    lambda lt: exp_tip(lt, stamp, CAMERA_FRAME, p, q), slot)

            if frame < 3:
                lt = log_time(frame, 7)
                stamp = lt - CAPTURE_LAG
                cam = camera(frame)
                put(TOPIC_CAMERA, s_camera, "CameraModel",
                    {"header": ros_header(stamp, CAMERA_FRAME), "height": cam["height"],
                     "width": cam["width"], "distortion_model": cam["distortion_model"],
                     "d": cam["D"], "k": cam["K"], "r": cam["R"], "p": cam["P"],
                     "binning_x": 1, "binning_y": 1,
                     "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}},
                    lambda lt: exp_camera(lt, stamp, CAMERA_FRAME, cam), 7)

            if frame % 2 == 0:  # outside the profile: listed and skipped
                lt = log_time(frame, 8)
                w.write_message("/rosout", s_log, {
                    "stamp": ros_header(lt, "")["stamp"], "level": 20, "name": "endoscope_driver",
                    "msg": f"frame {frame} captured", "file": "driver.cpp", "function": "capture",
                    "line": 120 + frame}, log_time=lt, publish_time=lt, sequence=frame)
                exp.skip("/rosout", "rcl_interfaces/msg/Log")
        w.finish()
    return exp.done()


# ---------------------------------------------------------------------------------------------
# ros1: rosbags serialises, the plain mcap writer lays the file out as `mcap convert` does
# ---------------------------------------------------------------------------------------------

ROS1 = get_typestore(Stores.ROS1_NOETIC)


def ros1_name(typename):
    """rosbags' `sensor_msgs/msg/Image` as ROS 1 (and a bag's connection header) names it."""
    return typename.replace("/msg/", "/")


def ros1_header(seq, stamp, frame_id):
    Header, Time = ROS1.types["std_msgs/msg/Header"], ROS1.types["builtin_interfaces/msg/Time"]
    return Header(seq=seq, stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000),
                  frame_id=frame_id)


def write_ros1(path, compression, layout):
    """What `mcap convert` writes for a rosbag: profile `ros1`; per connection (topic, md5sum) a
    schema named by the ROS 1 type, encoding `ros1msg`, data the connection's full message
    definition; channels with message encoding `ros1` and the rest of the connection header
    (topic, md5sum, callerid, latching) as metadata; one sequence counter over all messages."""
    exp = Expected("ros1", layout)
    with open(path, "wb") as f:
        w = McapWriter(f, compression=compression)
        w.start(profile="ros1", library="tests/python/make_fixtures.py")
        channels = {}
        seq = [0]

        def channel(topic, typename, callerid):
            if topic not in channels:
                msgdef, md5sum = ROS1.generate_msgdef(typename, ros_version=1)
                sid = w.register_schema(name=ros1_name(typename), encoding="ros1msg", data=msgdef.encode())
                metadata = {"topic": topic, "md5sum": md5sum, "callerid": callerid, "latching": "0"}
                channels[topic] = w.register_channel(topic=topic, message_encoding="ros1", schema_id=sid,
                                                     metadata=metadata)
            return channels[topic]

        def write(topic, typename, message, lt, callerid):
            w.add_message(channel_id=channel(topic, typename, callerid), log_time=lt, publish_time=lt,
                          sequence=seq[0], data=bytes(ROS1.serialize_ros1(message, typename)))
            seq[0] += 1

        T = ROS1.types
        u8 = lambda data: np.frombuffer(bytes(data), dtype=np.uint8)
        f64 = lambda values: np.array(values, dtype=np.float64)
        raw_encodings = ["rgb8", "bgr8", "mono8", "8UC3"]
        for frame in range(FRAMES):
            def put(topic, typename, kind, message, expected, slot):
                lt = log_time(frame, slot)
                write(topic, typename, message, lt, "/esd_recorder")
                exp.add(topic, ros1_name(typename), "ros1", kind, expected(lt))

            lt = log_time(frame, 0)
            stamp = lt - CAPTURE_LAG
            data = jpeg(frame)
            put(TOPIC_COMPRESSED, "sensor_msgs/msg/CompressedImage", "CompressedImage",
                T["sensor_msgs/msg/CompressedImage"](
                    header=ros1_header(frame, stamp, CAMERA_FRAME), format="jpeg", data=u8(data)),
                lambda lt: exp_compressed(lt, stamp, CAMERA_FRAME, "jpeg", data, (WIDTH, HEIGHT)), 0)

            def image_msg(seq_no, stamp, image):
                w_, h_, enc, step, pixels = image
                return T["sensor_msgs/msg/Image"](
                    header=ros1_header(seq_no, stamp, CAMERA_FRAME), height=h_, width=w_, encoding=enc,
                    is_bigendian=0, step=step, data=u8(pixels))

            lt = log_time(frame, 1)
            stamp = lt - CAPTURE_LAG
            image = raw(frame, raw_encodings[frame])
            put(TOPIC_RAW, "sensor_msgs/msg/Image", "RawImage", image_msg(frame, stamp, image),
                lambda lt: exp_raw(lt, stamp, CAMERA_FRAME, image), 1)

            if frame < 3:  # a mono8 confidence map with padded rows
                lt = log_time(frame, 2)
                stamp = lt - CAPTURE_LAG
                conf = raw(frame, "mono8", pad=4)
                put(TOPIC_CONFIDENCE, "sensor_msgs/msg/Image", "RawImage", image_msg(frame, stamp, conf),
                    lambda lt: exp_raw(lt, stamp, CAMERA_FRAME, conf), 2)

            for arm, topic, slot in [("left", TOPIC_JOINTS_LEFT, 3), ("right", TOPIC_JOINTS_RIGHT, 4)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                name, pos, vel, eff = joints(arm, frame)
                put(topic, "sensor_msgs/msg/JointState", "JointState",
                    T["sensor_msgs/msg/JointState"](header=ros1_header(frame, stamp, ""), name=name,
                                                    position=f64(pos), velocity=f64(vel), effort=f64(eff)),
                    lambda lt: exp_joints(lt, stamp, "", name, pos, vel, eff), slot)

            for arm, topic, slot in [("left", TOPIC_TIP_LEFT, 5), ("right", TOPIC_TIP_RIGHT, 6)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                p, q = tip(arm, frame)
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
                put(topic, "geometry_msgs/msg/PoseStamped", "TipPose",
                    T["geometry_msgs/msg/PoseStamped"](header=ros1_header(frame, stamp, CAMERA_FRAME), pose=pose),
                    lambda lt: exp_tip(lt, stamp, CAMERA_FRAME, p, q), slot)

            if frame < 3:
                lt = log_time(frame, 7)
                stamp = lt - CAPTURE_LAG
                cam = camera(frame)
                roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                            do_rectify=False)
                put(TOPIC_CAMERA, "sensor_msgs/msg/CameraInfo", "CameraModel",
                    T["sensor_msgs/msg/CameraInfo"](
                        header=ros1_header(frame, stamp, CAMERA_FRAME), height=cam["height"], width=cam["width"],
                        distortion_model=cam["distortion_model"], D=f64(cam["D"]), K=f64(cam["K"]),
                        R=f64(cam["R"]), P=f64(cam["P"]), binning_x=1, binning_y=1, roi=roi),
                    lambda lt: exp_camera(lt, stamp, CAMERA_FRAME, cam), 7)

            if frame % 2 == 0:  # outside the profile: listed and skipped
                lt = log_time(frame, 8)
                write("/rosout", "rosgraph_msgs/msg/Log", T["rosgraph_msgs/msg/Log"](
                    header=ros1_header(frame, lt, ""), level=2, name="/endoscope_driver",
                    msg=f"frame {frame} captured", file="driver.cpp", function="capture", line=120 + frame,
                    topics=[TOPIC_COMPRESSED]), lt, "/endoscope_driver")
                exp.skip("/rosout", "rosgraph_msgs/Log")
        w.finish()
    return exp.done()


# ---------------------------------------------------------------------------------------------
# foxglove protobuf: mcap_protobuf writer + foxglove_schemas_protobuf
# ---------------------------------------------------------------------------------------------


def pb_time(ns):
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def write_protobuf(path, compression, layout):
    exp = Expected("", layout)
    with open(path, "wb") as f:
        w = ProtobufWriter(f, compression=compression)
        raw_encodings = ["rgb8", "bgra8", "mono8", "rgba8"]
        for frame in range(FRAMES):
            def put(topic, kind, message, expected, slot):
                lt = log_time(frame, slot)
                w.write_message(topic, message, log_time=lt, publish_time=lt, sequence=frame)
                exp.add(topic, type(message).DESCRIPTOR.full_name, "protobuf", kind, expected(lt))

            lt = log_time(frame, 0)
            stamp = lt - CAPTURE_LAG
            data = jpeg(frame)
            put(TOPIC_COMPRESSED, "CompressedImage",
                CompressedImage(timestamp=pb_time(stamp), frame_id=CAMERA_FRAME, data=data, format="jpeg"),
                lambda lt: exp_compressed(lt, stamp, CAMERA_FRAME, "jpeg", data, (WIDTH, HEIGHT)), 0)

            lt = log_time(frame, 1)
            stamp = lt - CAPTURE_LAG
            image = raw(frame, raw_encodings[frame])
            put(TOPIC_RAW, "RawImage",
                RawImage(timestamp=pb_time(stamp), frame_id=CAMERA_FRAME, width=image[0],
                         height=image[1], encoding=image[2], step=image[3], data=image[4]),
                lambda lt: exp_raw(lt, stamp, CAMERA_FRAME, image), 1)

            if frame < 3:  # png frames: a colour one on a second image topic, mono confidence maps
                lt = log_time(frame, 2)
                stamp = lt - CAPTURE_LAG
                data_png = png(frame)
                put("/endoscope/image/png", "CompressedImage",
                    CompressedImage(timestamp=pb_time(stamp), frame_id=CAMERA_FRAME, data=data_png,
                                    format="png"),
                    lambda lt: exp_compressed(lt, stamp, CAMERA_FRAME, "png", data_png,
                                              (WIDTH // 2, HEIGHT // 2)), 2)
                lt = log_time(frame, 3)
                data_conf = png_mono(frame)
                # Frame 0 has no frame_id and a zero timestamp: all-default fields on the wire.
                conf_stamp, conf_frame = (0, "") if frame == 0 else (lt - CAPTURE_LAG, CAMERA_FRAME)
                put(TOPIC_CONFIDENCE, "CompressedImage",
                    CompressedImage(timestamp=pb_time(conf_stamp), frame_id=conf_frame, data=data_conf,
                                    format="png"),
                    lambda lt: exp_compressed(lt, conf_stamp, conf_frame, "png", data_conf,
                                              (RAW_W, RAW_H)), 3)

            for arm, topic, slot in [("left", TOPIC_TIP_LEFT, 5), ("right", TOPIC_TIP_RIGHT, 6)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                p, q = tip(arm, frame)
                put(topic, "TipPose",
                    PoseInFrame(timestamp=pb_time(stamp), frame_id=CAMERA_FRAME,
                                pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                                          orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]))),
                    lambda lt: exp_tip(lt, stamp, CAMERA_FRAME, p, q), slot)

            if frame < 3:
                lt = log_time(frame, 7)
                stamp = lt - CAPTURE_LAG
                cam = camera(frame)
                put(TOPIC_CAMERA, "CameraModel",
                    CameraCalibration(timestamp=pb_time(stamp), frame_id=CAMERA_FRAME, width=cam["width"],
                                      height=cam["height"], distortion_model=cam["distortion_model"],
                                      D=cam["D"], K=cam["K"], R=cam["R"], P=cam["P"]),
                    lambda lt: exp_camera(lt, stamp, CAMERA_FRAME, cam), 7)

            if frame % 2 == 1:  # outside the profile: listed and skipped
                lt = log_time(frame, 8)
                w.write_message("/log", Log(timestamp=pb_time(lt), level=Log.INFO, message=f"frame {frame}",
                                            name="recorder", file="recorder.py", line=7),
                                log_time=lt, publish_time=lt, sequence=frame)
                exp.skip("/log", "foxglove.Log")
        w.finish()
    return exp.done()


# ---------------------------------------------------------------------------------------------
# json: the plain mcap writer, jsonschema schemas
# ---------------------------------------------------------------------------------------------


def js_object(title, properties, required):
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "type": "object",
            "properties": properties, "required": required}


JS_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
JS_BYTES = {"type": "string", "contentEncoding": "base64"}
JS_NUMBERS = {"type": "array", "items": {"type": "number"}}
JS_STR = {"type": "string"}
JS_INT = {"type": "integer", "minimum": 0}
JS_POINTS = {"type": "array", "items": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}

JSON_SCHEMAS = {
    "foxglove.CompressedImage": js_object("foxglove.CompressedImage", {
        "timestamp": JS_TIME, "frame_id": JS_STR, "data": JS_BYTES, "format": JS_STR},
        ["timestamp", "frame_id", "data", "format"]),
    "foxglove.RawImage": js_object("foxglove.RawImage", {
        "timestamp": JS_TIME, "frame_id": JS_STR, "width": JS_INT, "height": JS_INT, "encoding": JS_STR,
        "step": JS_INT, "data": JS_BYTES},
        ["timestamp", "frame_id", "width", "height", "encoding", "step", "data"]),
    "foxglove.PoseInFrame": js_object("foxglove.PoseInFrame", {
        "timestamp": JS_TIME, "frame_id": JS_STR, "pose": {"type": "object", "properties": {
            "position": {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}},
            "orientation": {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}}}},
        ["timestamp", "frame_id", "pose"]),
    "foxglove.CameraCalibration": js_object("foxglove.CameraCalibration", {
        "timestamp": JS_TIME, "frame_id": JS_STR, "width": JS_INT, "height": JS_INT,
        "distortion_model": JS_STR, "D": JS_NUMBERS, "K": JS_NUMBERS, "R": JS_NUMBERS, "P": JS_NUMBERS},
        ["timestamp", "frame_id", "width", "height", "distortion_model", "D", "K", "R", "P"]),
    "sensor_msgs/msg/JointState": js_object("sensor_msgs/msg/JointState", {
        "header": {"type": "object", "properties": {
            "stamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nanosec": JS_INT}},
            "frame_id": JS_STR}},
        "name": {"type": "array", "items": JS_STR}, "position": JS_NUMBERS, "velocity": JS_NUMBERS,
        "effort": JS_NUMBERS}, ["header", "name"]),
    "esd.DissectionAnnotation": js_object("esd.DissectionAnnotation", {
        "image_timestamp_ns": JS_INT, "image_width": JS_INT, "image_height": JS_INT,
        "trajectories": JS_POINTS, "safety_margins": JS_POINTS, "clip": JS_STR},
        ["image_timestamp_ns", "image_width", "image_height", "trajectories", "safety_margins"]),
    "acme.Telemetry": js_object("acme.Telemetry", {
        "battery_v": {"type": "number"}, "mode": JS_STR}, ["battery_v", "mode"]),
}


def fg_time(ns):
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def b64(data):
    return base64.b64encode(data).decode("ascii")


def write_json(path, layout, **writer_options):
    exp = Expected("", layout)
    with open(path, "wb") as f:
        w = McapWriter(f, **writer_options)
        w.start(profile="", library="tests/python/make_fixtures.py")
        schema_ids = {name: w.register_schema(name=name, encoding="jsonschema",
                                              data=json.dumps(schema, indent=2).encode())
                      for name, schema in JSON_SCHEMAS.items()}
        channels = {}

        def channel(topic, schema):
            if topic not in channels:
                sid = 0 if schema is None else schema_ids[schema]
                channels[topic] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            return channels[topic]

        raw_encodings = ["rgb8", "bgr8", "mono8", "8UC4"]
        for frame in range(FRAMES):
            def put(topic, schema, kind, message, expected, slot):
                lt = log_time(frame, slot)
                w.add_message(channel_id=channel(topic, schema), log_time=lt, publish_time=lt,
                              sequence=frame, data=json.dumps(message).encode())
                exp.add(topic, schema, "json", kind, expected(lt))

            image_lt = log_time(frame, 0)
            stamp = image_lt - CAPTURE_LAG
            data = jpeg(frame)
            put(TOPIC_COMPRESSED, "foxglove.CompressedImage", "CompressedImage",
                {"timestamp": fg_time(stamp), "frame_id": CAMERA_FRAME, "data": b64(data), "format": "jpeg"},
                lambda lt: exp_compressed(lt, stamp, CAMERA_FRAME, "jpeg", data, (WIDTH, HEIGHT)), 0)

            lt = log_time(frame, 1)
            stamp = lt - CAPTURE_LAG
            image = raw(frame, raw_encodings[frame])
            message = {"timestamp": fg_time(stamp), "frame_id": CAMERA_FRAME, "width": image[0],
                       "height": image[1], "encoding": image[2], "step": image[3], "data": b64(image[4])}
            frame_id = CAMERA_FRAME
            if frame == 2:  # frame_id is optional in practice: a writer that leaves it out
                del message["frame_id"]
                frame_id = ""
            put(TOPIC_RAW, "foxglove.RawImage", "RawImage", message,
                lambda lt: exp_raw(lt, stamp, frame_id, image), 1)

            for arm, topic, slot in [("left", TOPIC_JOINTS_LEFT, 3), ("right", TOPIC_JOINTS_RIGHT, 4)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                name, pos, vel, eff = joints(arm, frame)
                msg = {"header": {"stamp": {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000},
                                  "frame_id": "base_link"}, "name": name, "position": pos}
                if vel:  # the right arm leaves velocity and effort out
                    msg["velocity"], msg["effort"] = vel, eff
                put(topic, "sensor_msgs/msg/JointState", "JointState", msg,
                    lambda lt: exp_joints(lt, stamp, "base_link", name, pos, vel, eff), slot)

            for arm, topic, slot in [("left", TOPIC_TIP_LEFT, 5), ("right", TOPIC_TIP_RIGHT, 6)]:
                lt = log_time(frame, slot)
                stamp = lt - CAPTURE_LAG
                p, q = tip(arm, frame)
                put(topic, "foxglove.PoseInFrame", "TipPose",
                    {"timestamp": fg_time(stamp), "frame_id": CAMERA_FRAME,
                     "pose": {"position": dict(zip("xyz", p)), "orientation": dict(zip("xyzw", q))}},
                    lambda lt: exp_tip(lt, stamp, CAMERA_FRAME, p, q), slot)

            if frame < 3:
                lt = log_time(frame, 7)
                stamp = lt - CAPTURE_LAG
                cam = camera(frame)
                put(TOPIC_CAMERA, "foxglove.CameraCalibration", "CameraModel",
                    {"timestamp": fg_time(stamp), "frame_id": CAMERA_FRAME, **cam},
                    lambda lt: exp_camera(lt, stamp, CAMERA_FRAME, cam), 7)

            if frame < 3:
                value = annotation(frame, image_lt)
                put(TOPIC_ANNOTATION, "esd.DissectionAnnotation", "Annotation", value,
                    lambda lt: exp_annotation(lt, value), 9)

            # Outside the profile: an unknown schema, and a channel without any schema.
            lt = log_time(frame, 8)
            w.add_message(channel_id=channel("/acme/telemetry", "acme.Telemetry"), log_time=lt,
                          publish_time=lt, sequence=frame,
                          data=json.dumps({"battery_v": 24.5 - 0.1 * frame, "mode": "cutting"}).encode())
            exp.skip("/acme/telemetry", "acme.Telemetry")
            if frame == 1:
                w.add_message(channel_id=channel("/acme/heartbeat", None), log_time=lt + 1,
                              publish_time=lt + 1, sequence=frame, data=b'{"alive": true}')
                exp.skip("/acme/heartbeat", "")
        w.finish()
    return exp.done()


# ---------------------------------------------------------------------------------------------


def main(out_dir):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    zstd = {"compression": "zstd", "chunked": True}
    files = {
        "ros2.mcap": lambda p: write_ros2(p, CompressionType.ZSTD, zstd),
        "ros2_lz4.mcap": lambda p: write_ros2(p, CompressionType.LZ4, {"compression": "lz4", "chunked": True}),
        "ros1.mcap": lambda p: write_ros1(p, CompressionType.ZSTD, zstd),
        "foxglove_protobuf.mcap": lambda p: write_protobuf(p, CompressionType.ZSTD, zstd),
        "json.mcap": lambda p: write_json(p, zstd, compression=CompressionType.ZSTD),
        "json_unchunked.mcap": lambda p: write_json(
            p, {"compression": "", "chunked": False}, compression=CompressionType.NONE, use_chunking=False),
    }
    expected = {"generator": "tests/python/make_fixtures.py", "files": {}}
    for name, write in files.items():
        value = write(out / name)
        # A variant holds the same messages as a file before it: say so instead of repeating them.
        for other, seen in expected["files"].items():
            if "same_messages_as" not in seen and (seen["topics"], seen["skipped"]) == (value["topics"], value["skipped"]):
                value = {k: v for k, v in value.items() if k not in ("topics", "skipped")}
                value["same_messages_as"] = other
                break
        expected["files"][name] = value
    with open(out / "expected.json", "w") as f:
        f.write(compact_json(expected) + "\n")


def compact_json(value, indent=0, width=110):
    """JSON with short containers on one line and longer ones broken up (diff-friendly, small)."""
    flat = json.dumps(value, sort_keys=True)
    if len(flat) + indent <= width or not isinstance(value, (dict, list)) or not value:
        return flat
    pad = " " * (indent + 1)
    if isinstance(value, dict):
        items = [f"{pad}{json.dumps(k)}: {compact_json(v, indent + 1, width)}" for k, v in sorted(value.items())]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    items = [pad + compact_json(v, indent + 1, width) for v in value]
    return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "fixtures")
