"""The message contract of ThermalSim: one frozen dataclass per message type, msgpack
encode/decode that validates, a JSON Schema per type, and the run-scoped topic keys.

Everything that crosses the bus is defined here and nowhere else.
"""
from thermalsim.protocols.codec import ProtocolError, decode, encode, json_schema, message_types
from thermalsim.protocols.messages import *  # noqa: F401,F403
from thermalsim.protocols.messages import __all__ as _messages_all
from thermalsim.protocols.topics import Topics, topic_type

__all__ = ["ProtocolError", "decode", "encode", "json_schema", "message_types", "Topics", "topic_type",
           *_messages_all]
