"""A minimal PX4 ULog writer for the tests, written from the file format's specification
(PX4 user guide, "ULog File Format"): a 16-byte header (magic ``ULog`` 01 12 35, version,
start timestamp), then messages of ``uint16 size, uint8 type, payload``: the flag bits ``B``,
format definitions ``F`` (``name:type field;...``, nested types by name), information ``I``,
parameters ``P``, then subscriptions ``A`` and data ``D`` (little-endian, packed), and optional
dropouts ``O``.  Only what the tests need: no appended data, no tagged logging.
"""

from __future__ import annotations

import struct

MAGIC = b"ULog\x01\x12\x35"
_CODES = {"uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "int32_t": "i", "uint16_t": "H", "int16_t": "h",
          "uint8_t": "B", "int8_t": "b", "float": "f", "double": "d", "bool": "?", "char": "c"}


def _message(kind: bytes, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), kind[0]) + payload


class ULogWriter:
    """Collect formats, topics and samples; `bytes()` gives the file."""

    def __init__(self, start_us: int = 0):
        self.start_us = start_us
        self.formats: dict[str, list[tuple[str, str]]] = {}
        self.info: list[tuple[str, str, bytes]] = []
        self.parameters: list[tuple[str, str, bytes]] = []
        self.topics: list[tuple[str, int]] = []
        self.samples: list[tuple[int, int, dict]] = []  # (timestamp, topic index, values)
        self.dropouts: list[tuple[int, int]] = []  # (timestamp at which it occurs, duration ms)

    def format(self, name: str, fields: list[tuple[str, str]]) -> None:
        """``fields``: (type, name); a type is a C type, ``type[N]``, or another format's name."""
        self.formats[name] = fields

    def add_info(self, key: str, value: str) -> None:
        data = value.encode()
        self.info.append((f"char[{len(data)}]", key, data))

    def add_parameter(self, key: str, value: float | int) -> None:
        if isinstance(value, int):
            self.parameters.append(("int32_t", key, struct.pack("<i", value)))
        else:
            self.parameters.append(("float", key, struct.pack("<f", value)))

    def subscribe(self, name: str, multi_id: int = 0) -> int:
        self.topics.append((name, multi_id))
        return len(self.topics) - 1

    def sample(self, topic: int, values: dict) -> None:
        self.samples.append((int(values["timestamp"]), topic, values))

    def dropout(self, timestamp_us: int, duration_ms: int) -> None:
        self.dropouts.append((timestamp_us, duration_ms))

    def _pack(self, name: str, values: dict) -> bytes:
        out = b""
        for kind, field in self.formats[name]:
            base, count = kind, None
            if "[" in kind:
                base, count = kind[:-1].split("[")
                count = int(count)
            items = values.get(field, [0] * count if count else 0)
            if count is None:
                items = [items]
            else:  # an array shorter than its type is padded with zeros (empty nested messages)
                items = list(items) + [0 if base in _CODES else {}] * (count - len(items))
            for item in items:
                if base in _CODES:
                    code = _CODES[base]
                    out += struct.pack("<" + code, item if code != "c" else bytes([item]))
                else:  # a nested message
                    out += self._pack(base, item if isinstance(item, dict) else {})
        return out

    def bytes(self) -> bytes:
        out = MAGIC + bytes([1]) + struct.pack("<Q", self.start_us)
        out += _message(b"B", bytes(8) + bytes(8) + bytes(24))
        for name, fields in self.formats.items():
            text = name + ":" + "".join(f"{kind} {field};" for kind, field in fields)
            out += _message(b"F", text.encode())
        for kind, key, data in self.info:
            label = f"{kind} {key}".encode()
            out += _message(b"I", bytes([len(label)]) + label + data)
        for kind, key, data in self.parameters:
            label = f"{kind} {key}".encode()
            out += _message(b"P", bytes([len(label)]) + label + data)
        for index, (name, multi_id) in enumerate(self.topics):
            out += _message(b"A", struct.pack("<BH", multi_id, index) + name.encode())
        events = [(t, 0, topic, values) for t, topic, values in self.samples]
        events += [(t, 1, duration, None) for t, duration in self.dropouts]
        for _, kind, what, values in sorted(events, key=lambda e: (e[0], e[1])):
            if kind == 0:
                name = self.topics[what][0]
                out += _message(b"D", struct.pack("<H", what) + self._pack(name, values))
            else:
                out += _message(b"O", struct.pack("<H", what))
        return out
