"""ROS logs: ROS 1 ``.bag`` files and ROS 2 bag folders (``.db3`` or ``.mcap`` storage) read
with the ``rosbags`` library, ROS 1 messages inside MCAP (``ros1`` encoding, ``ros1msg``
schemas) decoded with it, and ``sensor_msgs/Imu`` topics recognised by message type whatever
their names.

Raw channel names follow :mod:`importers.base`: ``<topic>.<field path>``. ROS message times
are the bag's record times (``log_time``) or the messages' ``header.stamp`` (``header``).

Gravity (REP-145): ``sensor_msgs/Imu.linear_acceleration`` is the specific force, so an IMU at
rest reads +9.81 m/s² upwards; the IMU mapping removes it with the message's own orientation
(``remove_gravity``); an IMU without orientation (all zeros, covariance[0] = -1) is refused by
the plausibility gate's quaternion check rather than imported with gravity in.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from importers.base import ChannelInfo, RawChannel, Reader
from importers.mcap_file import flatten, tokens
from importers.ros_messages import plain
from replay.errors import SessionError

IMU_TYPES = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")
_PLATFORM_WORDS = ("platform", "motion", "cueing", "hexapod", "simulator", "mp")
_VEHICLE_WORDS = ("vehicle", "chassis", "car", "base", "body", "ego")
ROS1_MAGIC = b"#ROSBAG V2.0\n"


def _is_ros2_bag_dir(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def bag_path(path: Path) -> Path | None:
    """The bag a path names: a ROS 1 ``.bag``, a ROS 2 bag folder, or a ``.db3``/``.mcap``
    storage file inside one (its folder); ``None`` when it is none of these.

    Parameters
    ----------
    path : Path
        A file or folder given as a session.

    Returns
    -------
    Path or None
        The bag (file or folder) rosbags opens.
    """
    if _is_ros2_bag_dir(path):
        return path
    if path.is_file() and path.suffix == ".db3" and _is_ros2_bag_dir(path.parent):
        return path.parent
    if path.is_file() and path.suffix == ".bag":
        return path
    return None


def _get(obj: Any, toks: Sequence[str | int]) -> Any:
    for tok in toks:
        obj = obj[tok]
    return obj


class RosbagReader(Reader):
    """ROS 1 ``.bag`` files and ROS 2 bag folders, through ``rosbags.highlevel.AnyReader``."""

    format = "rosbag"
    suffixes = (".bag", ".db3")

    def __init__(self, path: Path, *, time_source: str = "log_time", recover: bool = False):
        super().__init__(path, time_source=time_source, recover=recover)
        self.bag = bag_path(self.path) or self.path
        self._listing: list[ChannelInfo] | None = None
        self._types: dict[str, str] = {}

    @classmethod
    def sniff(cls, path: Path, head: bytes) -> bool:
        return head.startswith(ROS1_MAGIC)

    def _open(self) -> Any:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC if self.bag.suffix == ".bag" else Stores.LATEST)
        try:
            reader = AnyReader([self.bag], default_typestore=store)
            reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise SessionError(f"{self.path}: not a readable ROS bag: {exc}") from None
        return reader

    def channels(self) -> list[ChannelInfo]:
        if self._listing is not None:
            return self._listing
        out: list[ChannelInfo] = []
        topics: dict[str, dict[str, Any]] = {}
        reader = self._open()
        try:
            by_topic: dict[str, list[Any]] = {}
            for conn in reader.connections:
                by_topic.setdefault(conn.topic, []).append(conn)
            for topic, conns in by_topic.items():
                msgtype = conns[0].msgtype
                self._types[topic] = msgtype
                count = sum(int(c.msgcount) for c in conns)
                topics[topic] = {
                    "schema": msgtype,
                    "encoding": "ros1" if reader.is2 is False else "cdr",
                }
                first = next(reader.messages(connections=conns), None)
                if first is None:
                    out.append(ChannelInfo(name=topic, source=topic, count=0, numeric=False))
                    continue
                conn, _, raw = first
                try:
                    msg = plain(reader.deserialize(raw, conn.msgtype))
                except Exception as exc:
                    self.warnings.append(f"topic {topic}: cannot decode {msgtype}: {exc}; skipped")
                    out.append(ChannelInfo(name=topic, source=topic, count=count, numeric=False))
                    continue
                span = (reader.end_time - reader.start_time) * 1e-9
                rate = (count - 1) / span if count > 1 and span > 0 else None
                for path_, value in flatten(msg).items():
                    if value is None:
                        continue
                    out.append(
                        ChannelInfo(
                            name=f"{topic}.{path_}",
                            source=topic,
                            field=path_,
                            count=count,
                            rate_hz=rate,
                        )
                    )
        finally:
            reader.close()
        self.info.update(topics=topics, bag=str(self.bag))
        self._listing = out
        return out

    def read(self, names: Sequence[str]) -> dict[str, RawChannel]:
        listing = {c.name: c for c in self.channels()}
        wanted: dict[str, list[tuple[str, list[str | int]]]] = {}
        for n in names:
            if n not in listing or not listing[n].numeric:
                raise self._unknown(n)
            c = listing[n]
            wanted.setdefault(c.source, []).append((n, tokens(c.field)))
        times: dict[str, list[int]] = {t: [] for t in wanted}
        values: dict[str, list[list[float]]] = {t: [] for t in wanted}
        reader = self._open()
        try:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, stamp, raw in reader.messages(connections=conns):
                msg = plain(reader.deserialize(raw, conn.msgtype))
                if self.time_source == "header":
                    try:
                        st = msg["header"]["stamp"]
                        stamp = int(st["sec"]) * 1_000_000_000 + int(st["nanosec"])
                    except (KeyError, TypeError):
                        raise SessionError(
                            f"{self.path}: topic {conn.topic}: --time-source header, but "
                            f"{conn.msgtype} has no header.stamp"
                        ) from None
                times[conn.topic].append(int(stamp))
                values[conn.topic].append(
                    [float(_get(msg, toks)) for _, toks in wanted[conn.topic]]
                )
        finally:
            reader.close()
        out: dict[str, RawChannel] = {}
        t0 = min((ts[0] for ts in times.values() if ts), default=0)
        for topic, cols in wanted.items():
            # in file order: a stamp that steps back is the importer's to judge, not hidden
            t = (np.asarray(times[topic], dtype=np.int64) - t0) * 1e-9
            v = np.asarray(values[topic], dtype=np.float64).reshape(len(times[topic]), len(cols))
            for j, (name, _) in enumerate(cols):
                out[name] = RawChannel(t=t, values=v[:, j])
        return out

    def topic_types(self) -> dict[str, str]:
        """Message type of each topic (``sensor_msgs/msg/Imu``)."""
        self.channels()
        return dict(self._types)


def imu_topics(reader: Reader) -> list[str]:
    """Topics whose message type is ``sensor_msgs/Imu`` (ROS 1) or ``sensor_msgs/msg/Imu``.

    Parameters
    ----------
    reader : Reader
        An opened ROS bag or ROS 1 MCAP reader.

    Returns
    -------
    list of str
        The topic names, sorted.
    """
    reader.channels()
    topics = reader.info.get("topics") or {}
    return sorted(t for t, d in topics.items() if (d or {}).get("schema") in IMU_TYPES)


def _role(topic: str) -> str | None:
    words = [w for w in topic.lower().replace("-", "_").replace("/", "_").split("_") if w]
    if any(w in _PLATFORM_WORDS for w in words):
        return "cueing"
    if any(w in _VEHICLE_WORDS for w in words):
        return "chassis"
    return None


def imu_mapping_doc(reader: Reader) -> dict[str, Any] | None:
    """A mapping (TOML document) for a log whose IMU topics are found by message type.

    One IMU topic: the vehicle (the platform is then simulated). Two: the one whose name says
    platform/motion/cueing is the platform, the other the vehicle; when the names do not say,
    :class:`SessionError` asks for a mapping. ``None`` when the log has no IMU topic.

    Parameters
    ----------
    reader : Reader
        An opened ROS bag or ROS 1 MCAP reader.

    Returns
    -------
    dict or None
        The mapping document: ``name``, ``description`` and ``channels`` (each canonical
        channel's topic, field, unit and gravity removal).

    Raises
    ------
    SessionError
        More than two IMU topics, or two whose names do not say which is the platform.
    """
    topics = imu_topics(reader)
    if not topics:
        return None
    roles: dict[str, str] = {}
    if len(topics) == 1:
        roles = {"chassis": topics[0]}
    elif len(topics) == 2:
        guessed = {t: _role(t) for t in topics}
        a, b = topics
        if guessed[a] == "cueing" and guessed[b] != "cueing":
            roles = {"cueing": a, "chassis": b}
        elif guessed[b] == "cueing" and guessed[a] != "cueing":
            roles = {"cueing": b, "chassis": a}
    if not roles:
        raise SessionError(
            f"{reader.path}: {len(topics)} sensor_msgs/Imu topics ({', '.join(topics)}) and their "
            "names do not say which is the vehicle and which the platform: write a mapping "
            "(README, 'Importers and mappings') naming the topics, e.g. "
            f'chassis_ax = {{ source = "{topics[0]}", field = "linear_acceleration.x", '
            'remove_gravity = "orientation" }'
        )
    channels: dict[str, Any] = {}
    for world, topic in roles.items():
        for axis in "xyz":
            channels[f"{world}_a{axis}"] = {
                "source": topic,
                "field": f"linear_acceleration.{axis}",
                "unit": "m/s^2",
                "remove_gravity": "orientation",  # REP-145: the specific force holds +g
            }
        channels[f"{world}_roll"] = {
            "source": topic,
            "field": "orientation",
            "derive": "quaternion_roll",
        }
        channels[f"{world}_pitch"] = {
            "source": topic,
            "field": "orientation",
            "derive": "quaternion_pitch",
        }
    channels["chassis_yaw_rate"] = {
        "source": roles["chassis"],
        "field": "angular_velocity.z",
        "unit": "rad/s",
        "optional": True,
    }
    return {
        "name": "sensor_msgs/Imu by type",
        "description": "IMU topics found by message type: "
        + ", ".join(f"{w} <- {t}" for w, t in roles.items()),
        "channels": channels,
    }
