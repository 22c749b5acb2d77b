"""The layout of a C3D file read from its header and parameter section, before any frame.

A C3D file announces how many frames it holds, how many bytes a frame takes and where the
frames start; a hostile or damaged file can announce more than it holds (2.1e9 frames in a
2.5 KB file), no points at all, or a rate of 1e-30 Hz. :func:`inspect_c3d` reads the
512-byte header and walks the parameter section (bounded by the file's size) to find
``POINT:USED``, ``POINT:RATE``, ``POINT:SCALE``, ``POINT:FRAMES``, ``POINT:UNITS``,
``POINT:LABELS``, ``ANALOG:USED``, ``ANALOG:RATE`` and ``MANUFACTURER``, and
:meth:`C3DLayout.check` refuses a file whose body cannot hold one frame, that has no
points, or whose rate is outside :data:`RATE_RANGE`.

Frames are counted as the C3D reader (ezc3d) counts them: ``POINT:FRAMES`` when it is not 0,
else the header's last frame minus its first plus one; a frame is ``4 * POINT:USED`` point
words plus ``ANALOG:USED * (ANALOG:RATE / POINT:RATE)`` analog words, of 4 bytes when
``POINT:SCALE < 0`` (floating point) or 2 bytes (integers).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

from service.domain.movements import MovementError

__all__ = ["RATE_RANGE", "C3DParameter", "C3DLayout", "inspect_c3d", "is_c3d"]

#: Point rates a recording may have, Hz.
RATE_RANGE = (1.0, 100_000.0)
#: Processor types of the parameter section: Intel (little-endian IEEE), DEC (little-endian
#: words, VAX floats), MIPS (big-endian IEEE).
PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
BLOCK = 512


def is_c3d(head: bytes) -> bool:
    """Whether ``head`` (the first bytes of a file) starts like a C3D file: byte 2 is 0x50
    and the header holds binary words (a text line such as ``SPEED,...`` has no NUL)."""
    return len(head) >= 2 and head[1] == 0x50 and b"\0" in head[:512]


@dataclass(frozen=True)
class C3DParameter:
    """One parameter of the parameter section: its type, dimensions and where its data is.

    ``kind``: -1 characters, 1 bytes, 2 16-bit integers, 4 floats; ``offset`` is the byte
    offset of its data in the file (so a test, or :func:`patched_frames`, can change it).
    """

    kind: int
    dims: tuple[int, ...]
    offset: int
    values: tuple[float, ...] | tuple[str, ...]


@dataclass(frozen=True)
class C3DLayout:
    """What a C3D file says about itself (module notes)."""

    size: int
    processor: str
    parameters: dict[str, C3DParameter] = field(repr=False)
    header_points: int
    header_first: int
    header_last: int
    header_scale: float
    header_rate: float
    data_start: int

    def value(self, name: str, default: float | None = None) -> float | None:
        """The first number of parameter ``GROUP:NAME``, or ``default``."""
        p = self.parameters.get(name)
        if p is None or p.kind == -1 or not p.values:
            return default
        return float(p.values[0])

    def strings(self, name: str) -> list[str]:
        """The strings of a character parameter ``GROUP:NAME`` (stripped), or ``[]``."""
        p = self.parameters.get(name)
        if p is None or p.kind != -1:
            return []
        return [str(v).strip() for v in p.values]

    @property
    def points(self) -> int:
        """``POINT:USED`` (the header's count when the parameter is missing)."""
        return int(self.value("POINT:USED", self.header_points) or 0)

    @property
    def rate(self) -> float:
        """``POINT:RATE``, or the header's rate when the parameter is missing or 0."""
        rate = self.value("POINT:RATE", 0.0)
        return float(rate) if rate else self.header_rate

    @property
    def is_float(self) -> bool:
        """Frames of floats (``POINT:SCALE < 0``) rather than 16-bit integers."""
        scale = self.value("POINT:SCALE", self.header_scale)
        return scale is not None and scale < 0

    @property
    def frames_announced(self) -> int:
        """Frames the file says it holds (as the reader counts them, module notes)."""
        frames = int(self.value("POINT:FRAMES", 0) or 0)
        if frames < 0 and self.parameters["POINT:FRAMES"].kind == 2:
            frames += 1 << 16  # an unsigned count in a signed word (up to 65535 frames)
        return frames if frames > 0 else max(self.header_last - self.header_first + 1, 0)

    @property
    def frame_bytes(self) -> int:
        """Bytes of one frame: its point words and analog words."""
        analogs = int(self.value("ANALOG:USED", 0) or 0)
        analog_rate = self.value("ANALOG:RATE", 0.0) or 0.0
        per_frame = int(analog_rate / self.rate) if analogs and self.rate > 0 else 0
        return (4 * self.points + analogs * per_frame) * (4 if self.is_float else 2)

    @property
    def frames_in_body(self) -> int:
        """Whole frames between the data start and the end of the file."""
        body = self.size - (self.data_start - 1) * BLOCK
        return max(body, 0) // self.frame_bytes if self.frame_bytes > 0 else 0

    def describe(self) -> str:
        """One line of what the file says: points, frames, rate, data start."""
        return (
            f"the file ({self.size} bytes) announces {self.points} points "
            f"(POINT:USED), {self.frames_announced} frames of {self.frame_bytes} bytes at "
            f"{self.rate:g} Hz (POINT:RATE) from block {self.data_start}"
        )

    def check(self) -> None:
        """Refuse a file that holds no readable frame (module notes).

        Raises
        ------
        MovementError
            ``POINT:USED`` or ``POINT:RATE`` missing, ``POINT:USED`` 0, a rate outside
            :data:`RATE_RANGE`, a data block past the end of the file or a body shorter than
            one frame; the message says what the file announces.
        """
        low, high = RATE_RANGE
        missing = [n for n in ("POINT:USED", "POINT:RATE") if n not in self.parameters]
        if missing:
            raise MovementError(
                f"not a readable C3D file: the parameter section has no {' and '.join(missing)} "
                f"(required by the C3D format); {self.describe()}"
            )
        if self.points <= 0:
            raise MovementError(
                f"the C3D file holds no 3-D points (POINT:USED is {self.points}); {self.describe()}"
            )
        if not (math.isfinite(self.rate) and low <= self.rate <= high):
            raise MovementError(
                f"the C3D file's point rate POINT:RATE is {self.rate:g} Hz, outside "
                f"[{low:g}, {high:g}] Hz; {self.describe()}"
            )
        start = (self.data_start - 1) * BLOCK
        if self.data_start < 2 or start >= self.size:
            raise MovementError(
                f"the C3D file's data block starts at byte {start}, past the end of the file "
                f"({self.size} bytes): it holds no frames; {self.describe()}"
            )
        if self.frames_announced <= 0 or self.frames_in_body <= 0:
            raise MovementError(
                f"the C3D file holds no readable frame: {self.size - start} bytes after the "
                f"data start, {self.frames_announced} frames announced; {self.describe()}"
            )


def _dec_float(raw: bytes) -> float:
    """A VAX F float (DEC processor type) as a Python float."""
    value: float = struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
    return value


def inspect_c3d(data: bytes) -> C3DLayout:
    """The layout of a C3D file from its header and parameter section (module notes).

    ``data`` needs the header and the parameter section only (a file's first bytes do);
    ``size`` is taken as ``len(data)`` (pass the whole file to check its body).

    Raises
    ------
    MovementError
        Not a C3D file, or a header or parameter section that runs past the file.
    """
    size = len(data)
    if size < BLOCK or not is_c3d(data):
        raise MovementError("not a C3D file: no C3D header (byte 2 is not 0x50)")
    section = (data[0] - 1) * BLOCK
    if data[0] < 2 or section + 4 > size:
        raise MovementError(
            f"not a readable C3D file: the parameter section (block {data[0]}) is past the "
            f"end of the file ({size} bytes)"
        )
    processor = PROCESSORS.get(data[section + 3])
    if processor is None:
        raise MovementError(
            f"not a readable C3D file: unknown processor type {data[section + 3]} in the "
            "parameter section (84 Intel, 85 DEC, 86 MIPS)"
        )
    order = ">" if processor == "mips" else "<"

    def word(offset: int) -> int:
        value: int = struct.unpack_from(order + "H", data, offset)[0]
        return value

    def real(offset: int) -> float:
        raw = data[offset : offset + 4]
        if processor == "dec":
            return _dec_float(raw)
        value: float = struct.unpack(order + "f", raw)[0]
        return value

    blocks = data[section + 2]
    end = min(size, section + blocks * BLOCK) if blocks else size
    parameters = _parameters(data, section + 4, end, order, processor)
    return C3DLayout(
        size=size,
        processor=processor,
        parameters=parameters,
        header_points=word(2),
        header_first=word(6),
        header_last=word(8),
        header_scale=real(12),
        header_rate=real(20),
        data_start=word(16),
    )


def _parameters(
    data: bytes, position: int, end: int, order: str, processor: str
) -> dict[str, C3DParameter]:
    """``GROUP:NAME`` -> parameter, walking the records of the section up to ``end``."""
    groups: dict[int, str] = {}
    raw: list[tuple[int, str, int, tuple[int, ...], int]] = []
    while position + 2 <= end:
        length = abs(struct.unpack_from("b", data, position)[0])
        ident = struct.unpack_from("b", data, position + 1)[0]
        if length == 0 or ident == 0:
            break
        name_end = position + 2 + length
        if name_end + 2 > end:
            raise MovementError(
                f"not a readable C3D file: a parameter record at byte {position} runs past "
                "the parameter section"
            )
        name = data[position + 2 : name_end].decode("latin-1").strip().upper()
        step = struct.unpack_from(order + "h", data, name_end)[0]
        following = name_end + step if step > 0 else end
        if ident < 0:
            groups[-ident] = name
        else:
            at = name_end + 2
            if at + 2 > end:
                break
            kind = struct.unpack_from("b", data, at)[0]
            ndims = data[at + 1]
            dims = tuple(data[at + 2 : at + 2 + ndims])
            offset = at + 2 + ndims
            count = math.prod(dims) if dims else 1
            if kind not in (-1, 1, 2, 4) or offset + count * abs(kind) > end:
                raise MovementError(
                    f"not a readable C3D file: parameter {name!r} at byte {position} has "
                    f"type {kind} and dimensions {list(dims)} past the parameter section"
                )
            raw.append((ident, name, kind, dims, offset))
        if following <= position:
            break
        position = following
    out: dict[str, C3DParameter] = {}
    for ident, name, kind, dims, offset in raw:
        group = groups.get(ident)
        if group is not None:
            out[f"{group}:{name}"] = C3DParameter(
                kind, dims, offset, _values(data, kind, dims, offset, order, processor)
            )
    return out


def _values(
    data: bytes, kind: int, dims: tuple[int, ...], offset: int, order: str, processor: str
) -> tuple[float, ...] | tuple[str, ...]:
    count = math.prod(dims) if dims else 1
    if kind == -1:
        text = data[offset : offset + count].decode("latin-1")
        width = dims[0] if dims else len(text)
        return tuple(text[i : i + width] for i in range(0, len(text), max(width, 1)))
    if kind == 1:
        return tuple(float(b) for b in data[offset : offset + count])
    if kind == 2:
        return tuple(float(v) for v in struct.unpack_from(f"{order}{count}h", data, offset))
    if processor == "dec":
        return tuple(_dec_float(data[offset + 4 * i : offset + 4 * i + 4]) for i in range(count))
    return tuple(float(v) for v in struct.unpack_from(f"{order}{count}f", data, offset))
