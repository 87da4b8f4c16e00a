"""Decode protobuf messages from the schema an MCAP file or a Foxglove server carries (a FileDescriptorSet)."""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.json_format import MessageToDict


def decoder(schema_name: str, schema_data: bytes) -> Any:
    """The message class named ``schema_name`` (e.g. foxglove.FrameTransforms) built from ``schema_data``."""
    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


def decode(schema_name: str, schema_data: bytes, payload: bytes) -> dict[str, Any]:
    """The message as a dict (protobuf JSON mapping: camelCase field names, int64 as strings)."""
    return MessageToDict(decoder(schema_name, schema_data).FromString(payload))
