"""Write ROS 2 bags with ``rosbags`` for the tests (MCAP or sqlite3 storage)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.LATEST)
T = STORE.types
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


def _stamp(ns: int):
    return T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _pose(x: float, y: float, theta: float):
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(theta / 2),
                                          w=math.cos(theta / 2))
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                       orientation=q)


def pose_message(msgtype: str, ns: int, x: float, y: float, theta: float):
    header = T["std_msgs/msg/Header"](stamp=_stamp(ns), frame_id="field")
    if msgtype == "geometry_msgs/msg/PoseStamped":
        return T[msgtype](header=header, pose=_pose(x, y, theta))
    if msgtype == "geometry_msgs/msg/Pose2D":
        return T[msgtype](x=x, y=y, theta=theta)
    if msgtype == "nav_msgs/msg/Odometry":
        cov = np.zeros(36)
        return T[msgtype](
            header=header, child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(x, y, theta),
                                                           covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                    angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
                covariance=cov))
    raise ValueError(msgtype)


def voltage_message(values):
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/Float64MultiArray"](layout=layout,
                                               data=np.asarray(values, dtype=np.float64))


def write_bag(path: Path, storage: str, stamps_ns, poses, voltages=None,
              pose_type: str = "geometry_msgs/msg/PoseStamped", pose_topic: str = "/robot/pose",
              voltage_topic: str = "/robot/wheel_voltages", extra_topic: bool = True) -> Path:
    """A rosbag2 folder with one pose message per stamp (and voltages if given)."""
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as w:
        pc = w.add_connection(pose_topic, pose_type, typestore=STORE)
        vc = (w.add_connection(voltage_topic, "std_msgs/msg/Float64MultiArray", typestore=STORE)
              if voltages is not None else None)
        if extra_topic:  # a topic of another type, which the reader must leave alone
            sc = w.add_connection("/status", "std_msgs/msg/String", typestore=STORE)
            w.write(sc, int(stamps_ns[0]), STORE.serialize_cdr(
                T["std_msgs/msg/String"](data="go"), "std_msgs/msg/String"))
        for k, ns in enumerate(stamps_ns):
            x, y, th = (float(v) for v in poses[k])
            w.write(pc, int(ns), STORE.serialize_cdr(pose_message(pose_type, int(ns), x, y, th),
                                                     pose_type))
            if vc is not None:
                w.write(vc, int(ns), STORE.serialize_cdr(voltage_message(voltages[k]),
                                                         "std_msgs/msg/Float64MultiArray"))
    return path
