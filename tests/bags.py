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
              voltage_topic: str = "/robot/wheel_voltages", extra_topic: bool = True,
              header_ns=None) -> Path:
    """A rosbag2 folder with one pose message per stamp (and voltages if given); the
    header stamps are the bag's stamps unless ``header_ns`` gives others."""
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
            hdr = int(ns) if header_ns is None else int(header_ns[k])
            w.write(pc, int(ns), STORE.serialize_cdr(pose_message(pose_type, hdr, x, y, th),
                                                     pose_type))
            if vc is not None:
                w.write(vc, int(ns), STORE.serialize_cdr(voltage_message(voltages[k]),
                                                         "std_msgs/msg/Float64MultiArray"))
    return path


def write_ros1_bag(path: Path, stamps_ns, poses, voltages=None,
                   pose_topic: str = "/robot/pose",
                   voltage_topic: str = "/wheel_cmd") -> Path:
    """A ROS 1 bag (rosbags' rosbag1 writer): PoseStamped with header stamps, and
    Float32MultiArray commands if given."""
    from rosbags.rosbag1 import Writer as Writer1

    store = get_typestore(Stores.ROS1_NOETIC)
    t = store.types
    with Writer1(path) as w:
        pc = w.add_connection(pose_topic, "geometry_msgs/msg/PoseStamped", typestore=store)
        vc = (w.add_connection(voltage_topic, "std_msgs/msg/Float32MultiArray", typestore=store)
              if voltages is not None else None)
        for k, ns in enumerate(stamps_ns):
            x, y, th = (float(v) for v in poses[k])
            q = t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2),
                                                  w=math.cos(th / 2))
            msg = t["geometry_msgs/msg/PoseStamped"](
                header=t["std_msgs/msg/Header"](seq=k, stamp=t["builtin_interfaces/msg/Time"](
                    sec=int(ns) // 1_000_000_000, nanosec=int(ns) % 1_000_000_000),
                    frame_id="world"),
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q))
            # the bag's own time: received a few ms after the header's stamp
            w.write(pc, int(ns) + 3_000_000, store.serialize_ros1(
                msg, "geometry_msgs/msg/PoseStamped"))
            if vc is not None:
                layout = t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
                cmd = t["std_msgs/msg/Float32MultiArray"](
                    layout=layout, data=np.asarray(voltages[k], dtype=np.float32))
                w.write(vc, int(ns), store.serialize_ros1(cmd, "std_msgs/msg/Float32MultiArray"))
    return path


def write_tf_bag(path: Path, stamps_ns, poses, tilt: float = 0.0) -> Path:
    """An MCAP rosbag2 with /tf (odom->base_link and odom->camera) and /amcl_pose
    (PoseWithCovarianceStamped, the same poses)."""
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        tc = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=STORE)
        ac = w.add_connection("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped",
                              typestore=STORE)
        for k, ns in enumerate(stamps_ns):
            x, y, th = (float(v) for v in poses[k])
            hdr = T["std_msgs/msg/Header"](stamp=_stamp(int(ns)), frame_id="odom")
            # a small roll (tilt) folded into the quaternion: q = qz(th) * qx(tilt)
            cr, sr = math.cos(tilt / 2), math.sin(tilt / 2)
            cz, sz = math.cos(th / 2), math.sin(th / 2)
            q = T["geometry_msgs/msg/Quaternion"](x=cz * sr, y=sz * sr, z=sz * cr, w=cz * cr)

            def tf(child, dx, q=q, x=x, y=y, hdr=hdr):
                return T["geometry_msgs/msg/TransformStamped"](
                    header=hdr, child_frame_id=child,
                    transform=T["geometry_msgs/msg/Transform"](
                        translation=T["geometry_msgs/msg/Vector3"](x=x + dx, y=y, z=0.0),
                        rotation=q))
            msg = T["tf2_msgs/msg/TFMessage"](transforms=[tf("base_link", 0.0),
                                                          tf("camera", 0.1)])
            w.write(tc, int(ns), STORE.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
            amcl = T["geometry_msgs/msg/PoseWithCovarianceStamped"](
                header=hdr, pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=_pose(x, y, th), covariance=np.zeros(36)))
            w.write(ac, int(ns), STORE.serialize_cdr(
                amcl, "geometry_msgs/msg/PoseWithCovarianceStamped"))
    return path


def strip_definitions(bag: Path) -> Path:
    """A sqlite3 rosbag2 folder made like an older distro's: no type definitions inside
    (the message_definitions table emptied, the hashes cleared)."""
    import sqlite3

    (db,) = bag.glob("*.db3")
    con = sqlite3.connect(db)
    with con:
        con.execute("DELETE FROM message_definitions")
        con.execute("UPDATE topics SET type_description_hash = ''")
    con.close()
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    import re

    meta.write_text(re.sub(r"type_description_hash: \S+", "type_description_hash: ''", text))
    return bag
