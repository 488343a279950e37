"""The byte layouts of the binary messages (docs/schemas/binary-messages.json), from the
structs of :mod:`experiment.wire.messages` themselves."""

from __future__ import annotations

import struct
from typing import Any

from ..core.scene import COLORS
from . import messages as m

_TYPES = {"s": "char", "H": "uint16", "B": "uint8", "I": "uint32", "Q": "uint64", "d": "float64", "x": "pad"}


def binary() -> dict[str, Any]:
    """Byte layouts of the 90 Hz streams: offsets, types, units, and what the loop refuses."""
    names = {
        "tracker": (
            "magic version _ seq t_src x y z qw qx qy qz",
            m._TRACKER,
            m.TRACKER_MAGIC,
            "hil/<rig>/tracker/<device>",
        ),
        "joystick": ("magic version _ seq t_src value", m._JOYSTICK, m.JOYSTICK_MAGIC, "hil/<rig>/joystick/<device>"),
        "pad": ("magic version _ seq t_src right up", m._PAD, m.PAD_MAGIC, "hil/<rig>/pad/<device>"),
        "vehicle": (
            "magic version state color seq t_src tick t x_veh v_veh a_veh y_ped v_ped x_ped intention t_end ehmi",
            m._VEHICLE,
            m.VEHICLE_MAGIC,
            "hil/<rig>/vehicle",
        ),
        "pedestrians": (
            "magic version count kerbs seq t_src tick "
            + " ".join(f"x_{i} y_{i} intention_{i}" for i in range(1, m.MAX_PEDESTRIANS + 1)),
            m._PEDESTRIANS,
            m.PEDESTRIANS_MAGIC,
            "hil/<rig>/pedestrians",
        ),
    }
    units = {"t_src": "s", "x": "m", "y": "m", "z": "m", "t": "s", "x_veh": "m", "v_veh": "m/s", "a_veh": "m/s²"}
    units |= {"y_ped": "m", "v_ped": "m/s", "x_ped": "m", "t_end": "s"}
    units |= {f"{c}_{i}": "m" for c in "xy" for i in range(1, m.MAX_PEDESTRIANS + 1)}
    out: dict[str, Any] = {"byte_order": "little", "version": m.VERSION, "messages": {}}
    for kind, (fields, layout, magic, key) in names.items():
        out["messages"][kind] = _layout(fields, layout, magic, key, units)
    t, j, v = out["messages"]["tracker"], out["messages"]["joystick"], out["messages"]["vehicle"]
    t["refused"] = {
        "nonfinite": "any float64 field NaN or infinite",
        "range": f"abs(x), abs(y) or abs(z) > {m.MAX_POSITION} m, or quaternion norm outside [0.9, 1.1]",
    }
    t["limits"] = {"position_abs_max": m.MAX_POSITION, "quaternion_norm": [0.9, 1.1]}
    j["refused"] = {"nonfinite": "t_src or value NaN or infinite", "range": "value outside [0, 1]"}
    j["limits"] = {"value": [0.0, 1.0]}
    p = out["messages"]["pad"]
    p["refused"] = {"nonfinite": "any float64 field NaN or infinite", "range": "right or up outside [-1, 1]"}
    p["limits"] = {"right": [-1.0, 1.0], "up": [-1.0, 1.0]}
    w = out["messages"]["pedestrians"]
    w["refused"] = {
        "range": f"count outside 1..{m.MAX_PEDESTRIANS}, a kerb bit beyond count, abs(x) or abs(y) > "
        f"{m.MAX_POSITION} m, or an intention outside [0, 1]",
        "nonfinite": "t_src, or x, y or intention of one of the first count pedestrians, NaN or infinite",
    }
    w["codes"] = {"kerbs": "bit i set: pedestrian i+1 starts from the opposite kerb", "unused slots": "NaN"}
    v["codes"] = {
        "state": list(m.VEHICLE_STATES),
        "color": ["none", *COLORS],
        "ehmi": ["off", "cruising", "yielding", "about_to_go"],
    }
    for msg in out["messages"].values():
        msg.setdefault("refused", {})
        msg["refused"] |= {
            "size": f"not {msg['size']} bytes",
            "magic": f"not {msg['magic']}",
            "version": f"not {m.VERSION}",
        }
    return {"$comment": "byte layouts of the binary messages of docs/WIRE.md", **out}


def _layout(fields: str, layout: struct.Struct, magic: bytes, key: str, units: dict[str, str]) -> dict[str, Any]:
    """One message's byte layout: each field's name, type, offset and unit."""
    rows: list[dict[str, Any]] = []
    offset, it = 0, iter(fields.split())
    fmt = layout.format.lstrip("<")
    i = 0
    while i < len(fmt):
        count = ""
        while fmt[i].isdigit():
            count, i = count + fmt[i], i + 1
        code, i = fmt[i], i + 1
        n = int(count or 1)
        if code == "x":
            if count or not rows or rows[-1]["type"] != "pad":
                rows.append({"name": "pad", "type": "pad", "offset": offset, "size": n})
                next(it)
            else:
                rows[-1]["size"] += 1
            offset += n
            continue
        for _ in range(1 if code == "s" else n):
            name = next(it)
            size = n if code == "s" else {"H": 2, "B": 1, "I": 4, "Q": 8, "d": 8}[code]
            row = {"name": name, "type": f"char[{n}]" if code == "s" else _TYPES[code], "offset": offset}
            if name in units:
                row["unit"] = units[name]
            rows.append(row)
            offset += size
    return {
        "key": key,
        "size": layout.size,
        "struct": layout.format,
        "magic": magic.decode(),
        "fields": rows,
    }
