"""Reading static geoms out of an MJCF file and hiding the batched ones in it."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from simvo.sim.procedural import GeomSpec
from simvo.sim.batching._common import COLLISION_ONLY_GROUP


# ----------------------------------------------------------------------------- static MJCF geoms

#: Orientation attributes :func:`static_geoms_from_mjcf` does not convert (such geoms stay as they are).
_UNSUPPORTED_FRAME_ATTRS = ("axisangle", "xyaxes", "zaxis", "fromto")


def _floats(text: str | None) -> tuple[float, ...] | None:
    return None if text is None else tuple(float(v) for v in text.split())


def static_geoms_from_mjcf(xml: bytes) -> list[GeomSpec]:
    """The ``<worldbody>``'s direct ``<geom>`` children of a hand-written scene file, as GeomSpecs.

    So that static scenes (``scenes/ci_small``) are drawn through merged meshes like procedural
    ones. Read: ``name``, ``class``, ``type``, ``pos``, ``size``, ``quat`` or ``euler``, ``mesh``,
    ``material``. ``euler`` is taken in radians with MuJoCo's default sequence ``xyz`` (intrinsic:
    R = Rx Ry Rz), as simvo's scenes compile (``<compiler angle="radian"/>``, no ``eulerseq``).
    Geoms without a name, class or material, with an explicit ``group``, or posed by
    ``axisangle``/``xyaxes``/``zaxis``/``fromto`` are not returned (they stay drawn as written).
    Frame: z-up world, metres; values at full precision (not rounded as GeomSpec.make does).
    """
    from scipy.spatial.transform import Rotation

    root = ET.fromstring(xml)
    out: list[GeomSpec] = []
    for body in root.iter("worldbody"):
        for el in body.findall("geom"):
            a = el.attrib
            if not all(k in a for k in ("name", "class", "material")) or "group" in a:
                continue
            if any(k in a for k in _UNSUPPORTED_FRAME_ATTRS):
                continue
            quat = _floats(a.get("quat"))
            if quat is None and "euler" in a:
                x, y, z, w = Rotation.from_euler("XYZ", _floats(a["euler"])).as_quat()
                quat = (float(w), float(x), float(y), float(z))
            out.append(GeomSpec(name=a["name"], cls=a["class"], gtype=a.get("type", "sphere"),
                                pos=_floats(a.get("pos", "0 0 0")), size=_floats(a.get("size")), quat=quat,
                                mesh=a.get("mesh"), material=a["material"]))
    return out


def hide_geoms_in_mjcf(xml: bytes, names: set[str], group: int = COLLISION_ONLY_GROUP) -> bytes:
    """The scene file with ``group="<group>"`` set on the named worldbody geoms (nothing else changed
    but comments, which are dropped)."""
    root = ET.fromstring(xml)
    for body in root.iter("worldbody"):
        for el in body.findall("geom"):
            if el.get("name") in names:
                el.set("group", str(int(group)))
    return ET.tostring(root, encoding="utf-8")


#: Size of each level's tessellation relative to the scene's (numslices, numstacks), level 1 on.
