"""The scene's materials as batching needs them: kind of texture, repeat, and the ``__uv``/``__2d`` twins."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass


# ----------------------------------------------------------------------------- materials


@dataclass(frozen=True)
class _Material:
    name: str  # material the batch geom uses
    kind: str  # "none", "2d" or "cube"
    texuniform: bool
    texrepeat: tuple[float, float]


def _asset_elements(assets: dict[str, bytes]) -> tuple[dict[str, ET.Element], dict[str, ET.Element]]:
    materials, textures = {}, {}
    for name, blob in assets.items():
        if not name.endswith(".xml"):
            continue
        root = ET.fromstring(blob)
        for el in root.iter("material"):
            materials[el.get("name")] = el
        for el in root.iter("texture"):
            if el.get("name"):
                textures[el.get("name")] = el
    return materials, textures


def _attrs(el: ET.Element, skip: tuple[str, ...]) -> str:
    return " ".join(f'{k}="{v}"' for k, v in el.attrib.items() if k not in skip)


class _MaterialTable:
    """How each material's texture maps, and the 2D twins cube-textured batches need."""

    def __init__(self, assets: dict[str, bytes]):
        self._materials, self._textures = _asset_elements(assets)
        self._resolved: dict[str, _Material | None] = {}
        self.asset_xml: list[str] = []
        self._twinned_textures: set[str] = set()

    def get(self, name: str | None) -> _Material | None:
        """The batch material of ``name``, or None if geoms of it must stay unbatched."""
        if name not in self._resolved:
            self._resolved[name] = self._resolve(name)
        return self._resolved[name]

    def _resolve(self, name: str | None) -> _Material | None:
        if name is None:
            return None  # geom colour from rgba/defaults: not handled
        el = self._materials.get(name)
        if el is None or len(el):
            return None  # unknown, or with <layer> children
        repeat = tuple(float(v) for v in el.get("texrepeat", "1 1").split())
        uniform = el.get("texuniform", "false") == "true"
        tex_name = el.get("texture")
        if tex_name is None:
            return _Material(name, "none", uniform, repeat)
        tex = self._textures.get(tex_name)
        if tex is None:
            return None
        ttype = tex.get("type", "cube")
        if ttype == "2d":
            kind, twin_tex = "2d", tex_name
        else:
            one_file = tex.get("file") is not None and tex.get("gridsize") in (None, "1 1") and not tex.get("builtin")
            if ttype != "cube" or uniform or not one_file:
                return None
            kind, twin_tex = "cube", f"{tex_name}__2d"
            if twin_tex not in self._twinned_textures:
                self._twinned_textures.add(twin_tex)
                self.asset_xml.append(f'<texture name="{twin_tex}" type="2d" {_attrs(tex, ("name", "type"))}/>')
        # the batch's texture coordinates are final: the twin neither repeats nor scales them
        twin = f"{name}__uv"
        rest = _attrs(el, ("name", "texture", "texuniform", "texrepeat"))
        self.asset_xml.append(f'<material name="{twin}" texture="{twin_tex}"{" " + rest if rest else ""}/>')
        return _Material(twin, kind, uniform, repeat)
