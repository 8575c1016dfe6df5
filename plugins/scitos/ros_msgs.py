"""Full ROS 2 message definitions for the topics the simulator logs.

MCAP's ``ros2msg`` schema encoding wants the top-level definition followed
by every dependency, each introduced by a line of 80 ``=`` and ``MSG:
package/Type`` (the layout ``ros2 bag record`` writes), so independent
readers (Foxglove, rosbags, mcap-ros2-support) can decode without a ROS
installation. The texts below are those of ROS 2 Humble with comments
removed.
"""

from __future__ import annotations

SEPARATOR = "=" * 80

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
_POINT = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_POSE = "Point position\nQuaternion orientation\n"
_TRANSFORM = "Vector3 translation\nQuaternion rotation\n"
_TRANSFORM_STAMPED = "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"

_LASER_SCAN = (
    "std_msgs/Header header\n"
    "float32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
    "float32 time_increment\nfloat32 scan_time\n"
    "float32 range_min\nfloat32 range_max\n"
    "float32[] ranges\nfloat32[] intensities\n"
)
_TWIST = "Vector3 linear\nVector3 angular\n"
_POSE_STAMPED = "std_msgs/Header header\nPose pose\n"
_TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms\n"


def _msgdef(top: str, deps: list[tuple[str, str]]) -> str:
    parts = [top.rstrip("\n")]
    for name, text in deps:
        parts.append(f"{SEPARATOR}\nMSG: {name}\n{text.rstrip(chr(10))}")
    return "\n".join(parts) + "\n"


MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/LaserScan": _msgdef(
        _LASER_SCAN, [("std_msgs/Header", _HEADER), ("builtin_interfaces/Time", _TIME)]
    ),
    "geometry_msgs/msg/Twist": _msgdef(_TWIST, [("geometry_msgs/Vector3", _VECTOR3)]),
    "geometry_msgs/msg/PoseStamped": _msgdef(
        _POSE_STAMPED,
        [
            ("std_msgs/Header", _HEADER),
            ("builtin_interfaces/Time", _TIME),
            ("geometry_msgs/Pose", _POSE),
            ("geometry_msgs/Point", _POINT),
            ("geometry_msgs/Quaternion", _QUATERNION),
        ],
    ),
    "tf2_msgs/msg/TFMessage": _msgdef(
        _TF_MESSAGE,
        [
            ("geometry_msgs/TransformStamped", _TRANSFORM_STAMPED),
            ("std_msgs/Header", _HEADER),
            ("builtin_interfaces/Time", _TIME),
            ("geometry_msgs/Transform", _TRANSFORM),
            ("geometry_msgs/Vector3", _VECTOR3),
            ("geometry_msgs/Quaternion", _QUATERNION),
        ],
    ),
}
