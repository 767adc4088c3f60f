"""ROS message decoding shared by the ROS bag reader and the MCAP reader (``rosbags``).

:func:`ros1_decoder` decodes ROS 1 serialized messages from their ``ros1msg`` definition (MCAP
``ros1`` encoding, ROS 1 bags); :func:`plain` turns a decoded message into dicts and lists.
Kept apart from :mod:`importers.ros` so that :mod:`importers.mcap_file` and the bag reader
both import it, one way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["plain", "ros1_decoder"]


def plain(obj: Any) -> Any:
    """A rosbags message (dataclasses, NumPy arrays) as dicts and lists of numbers.

    Parameters
    ----------
    obj : object
        A decoded message or one of its fields.

    Returns
    -------
    object
        Dicts for messages, lists for arrays, numbers and strings as they are.
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if not f.name.startswith("_")
        }
    if isinstance(obj, np.ndarray):
        return obj.tolist() if obj.size <= 64 else None
    if isinstance(obj, list | tuple):
        return [plain(x) for x in obj] if len(obj) <= 64 else None
    return obj


def ros1_decoder(schema_name: str, msgdef: bytes) -> Callable[[bytes], Any]:
    """A decoder of ROS 1 serialized messages (MCAP ``ros1`` encoding) from the schema's
    ``ros1msg`` text (the concatenated definition of ``gendeps --cat``).

    Parameters
    ----------
    schema_name : str
        The message type, ``package/Name`` (``sensor_msgs/Imu``).
    msgdef : bytes
        The MCAP schema's data: the type's definition followed by those it uses.

    Returns
    -------
    callable
        ``decode(raw) -> message`` for one serialized message.
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    types = get_types_from_msg(msgdef.decode("utf-8", errors="replace"), schema_name)
    store.register(types)
    name = next(iter(types))  # the message itself comes first, normalised (pkg/msg/Type)

    def decode(data: bytes) -> Any:
        return plain(store.deserialize_ros1(data, name))

    return decode
