"""First-person offscreen rendering of a corridor layout with Panda3D's software renderer.

Each :class:`CorridorRenderer` owns its own ``GraphicsEngine``, scene graph, cameras and offscreen
buffers on the shared ``TinyOffscreenGraphicsPipe`` (``p3tinydisplay``: no GPU, no display
needed), so several renderers live side by side in one process and never render each other's
buffers. Pixels are bit-exact for a given state: every surface sits in the ``fixed`` cull bin with
a sort key derived from its grid position, so draw order never depends on creation history.

Scene: white walls (one merged mesh of straight runs), one floor quad and one ceiling quad under
the whole maze, an ambient light and one directional light. Walls use Materials (tinydisplay
would apply vertex colours twice under lighting). The shading normals of the walls are tilted
upwards (a wrap-lighting trick) so that all four wall orientations receive some direct light and
get four clearly different shades; with flat normals the two walls facing away from a single
directional light would both be lit by the ambient term alone and look the same.

Faces that a task may decorate (colour cues, arrows) share one vertex array; one node per style
(plain, green, red, each arrow) draws the faces that carry that style in the current episode, so
the node count stays small whatever the layout. Colour cues are unlit flat colours (equally vivid
on any wall). "Gates" (walls closing a branch for one episode) are cached nodes stashed/unstashed.
"""

from __future__ import annotations

import atexit
import math
import weakref
from collections.abc import Iterable

import numpy as np

from ssoc.envs.corridor.layout import Cell, Layout, step

__all__ = ["CorridorRenderer", "FACE_STYLES", "Face"]

Face = tuple[int, int, int]
"""A wall face ``(row, col, d)``: side ``d`` of floor cell ``(row, col)``."""

FACE_STYLES = ("plain", "green", "red", "arrow_left", "arrow_right", "arrow_down", "arrow_up")

WALL_HEIGHT = 2.0
CAMERA_HEIGHT = 1.0
AMBIENT = 0.30
DIFFUSE = 0.78
LIGHT_ELEVATION_DEG = 60.0
# Horizontal azimuth with tan = 1/3 spreads the four wall shades evenly.
LIGHT_AZIMUTH_DEG = math.degrees(math.atan2(1.0, 3.0))
# Tilt so that the wall facing away from the light gets exactly zero direct light:
# tan(tilt) * tan(elevation) = cos(azimuth).
NORMAL_TILT_RAD = math.atan(math.cos(math.radians(LIGHT_AZIMUTH_DEG)) / math.tan(math.radians(LIGHT_ELEVATION_DEG)))
FLOOR_GRAY = 0.42
CEILING_GRAY = 0.55
COLORS = {
    "white": (1.0, 1.0, 1.0),
    "green": (0.15, 0.85, 0.20),
    "red": (0.90, 0.12, 0.10),
    "floor": (FLOOR_GRAY,) * 3,
    "ceiling": (CEILING_GRAY,) * 3,
}

_QUAD_TRIS = np.array([0, 1, 2, 0, 2, 3], np.uint32)
_PIPE = None
_LIVE: weakref.WeakSet[CorridorRenderer] = weakref.WeakSet()


def _pipe():  # noqa: ANN202 - panda3d type
    """The process-wide TinyOffscreenGraphicsPipe (configures Panda3D on first use)."""
    global _PIPE
    if _PIPE is None:
        from panda3d.core import GraphicsPipeSelection, loadPrcFileData

        loadPrcFileData(
            "ssoc-corridor",
            "load-display p3tinydisplay\nwindow-type offscreen\naudio-library-name null\nsync-video #f\n"
            "notify-level-display error\n",
        )
        sel = GraphicsPipeSelection.getGlobalPtr()
        pipe = sel.makePipe("TinyOffscreenGraphicsPipe", "p3tinydisplay")
        if pipe is None:
            raise RuntimeError("Panda3D could not create a TinyOffscreenGraphicsPipe (p3tinydisplay missing?)")
        _PIPE = pipe
    return _PIPE


@atexit.register
def _close_all() -> None:
    for r in list(_LIVE):
        r.close()


def _arrow_image(size: int = 64) -> np.ndarray:
    """A right-pointing dark arrow on white, as a ``(size, size)`` uint8 image (row 0 = top)."""
    v, u = np.mgrid[0:size, 0:size]
    x = (u + 0.5) / size
    y = (v + 0.5) / size - 0.5
    shaft = (x >= 0.08) & (x <= 0.55) & (np.abs(y) <= 0.13)
    head = (x >= 0.50) & (x <= 0.92) & (np.abs(y) <= 0.36 * (0.92 - x) / 0.42)
    img = np.full((size, size), 255, np.uint8)
    img[shaft | head] = 25
    return img


def _heading_vec(d: int) -> tuple[float, float]:
    return ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))[d]


class CorridorRenderer:
    """Renders first-person views of one layout.

    Args:
        layout: the maze.
        image_size: observation size ``(height, width)``.
        view_size: size ``(height, width)`` of the larger view from :meth:`render_view`.
        fov_deg: horizontal field of view in degrees.
        special_faces: wall faces that may get a per-episode style (see :meth:`set_face_styles`).
    """

    def __init__(
        self,
        layout: Layout,
        image_size: tuple[int, int] = (36, 64),
        view_size: tuple[int, int] = (240, 426),
        fov_deg: float = 90.0,
        special_faces: Iterable[Face] = (),
    ) -> None:
        from panda3d import core as p3d

        self._p3d = p3d
        self.layout = layout
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.view_size = (int(view_size[0]), int(view_size[1]))
        self.fov_deg = float(fov_deg)
        self._closed = False
        pipe = _pipe()
        self._engine = p3d.GraphicsEngine(pipe)
        self._root = p3d.NodePath("corridor")
        self._rig = self._root.attachNewNode("rig")
        self._materials = {k: self._material(v) for k, v in COLORS.items()}
        self._textures = self._make_textures()
        self._setup_lights()
        self._special_index: dict[Face, int] = {}
        self._style_nodes: dict[str, object] = {}
        self._styles: dict[Face, str] = {}
        self._n_colored = 0
        self._gate_nodes: dict[frozenset, object] = {}
        self._active_gates: frozenset = frozenset()
        self._build_static(set(special_faces))
        self._obs = self._make_output("obs", self.image_size)
        self._view = None
        _LIVE.add(self)

    # ------------------------------------------------------------------ setup
    def _material(self, rgb: tuple[float, float, float]):  # noqa: ANN202
        m = self._p3d.Material()
        m.setAmbient((*rgb, 1.0))
        m.setDiffuse((*rgb, 1.0))
        return m

    def _make_textures(self) -> dict[str, object]:
        p3d = self._p3d
        right = _arrow_image()
        imgs = {
            "arrow_right": right,
            "arrow_left": right[:, ::-1],
            "arrow_down": np.rot90(right, k=-1),  # rotate clockwise: right -> down
            "arrow_up": np.rot90(right, k=1),
        }
        out = {}
        for name, img in imgs.items():
            tex = p3d.Texture(name)
            h, w = img.shape
            tex.setup2dTexture(w, h, p3d.Texture.TUnsignedByte, p3d.Texture.FLuminance)
            tex.setRamImage(np.ascontiguousarray(img[::-1]).tobytes())  # Panda rows are bottom-up
            tex.setMinfilter(p3d.SamplerState.FTLinearMipmapLinear)
            tex.setMagfilter(p3d.SamplerState.FTLinear)
            tex.setWrapU(p3d.SamplerState.WMClamp)
            tex.setWrapV(p3d.SamplerState.WMClamp)
            out[name] = tex
        return out

    def _setup_lights(self) -> None:
        p3d = self._p3d
        amb = p3d.AmbientLight("ambient")
        amb.setColor((AMBIENT, AMBIENT, AMBIENT, 1.0))
        self._root.setLight(self._root.attachNewNode(amb))
        sun = p3d.DirectionalLight("sun")
        sun.setColor((DIFFUSE, DIFFUSE, DIFFUSE, 1.0))
        az, el = math.radians(LIGHT_AZIMUTH_DEG), math.radians(LIGHT_ELEVATION_DEG)
        to_light = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        sun.setDirection(p3d.LVector3(-to_light[0], -to_light[1], -to_light[2]))
        self._root.setLight(self._root.attachNewNode(sun))

    def _geom_node(self, name: str, quads: list, textured: bool = False):  # noqa: ANN202
        """One GeomNode from quads ``(corners[4], normal, uvs[4] | None)`` (corners counter-clockwise)."""
        p3d = self._p3d
        fmt = p3d.GeomVertexFormat.getV3n3t2() if textured else p3d.GeomVertexFormat.getV3n3()
        vdata = p3d.GeomVertexData(name, fmt, p3d.Geom.UHStatic)
        vdata.uncleanSetNumRows(4 * len(quads))
        vw = p3d.GeomVertexWriter(vdata, "vertex")
        nw = p3d.GeomVertexWriter(vdata, "normal")
        tw = p3d.GeomVertexWriter(vdata, "texcoord") if textured else None
        tris = p3d.GeomTriangles(p3d.Geom.UHStatic)
        for i, (corners, normal, uvs) in enumerate(quads):
            for k, v in enumerate(corners):
                vw.setData3(*v)
                nw.setData3(*normal)
                if tw is not None:
                    tw.setData2(*(uvs[k] if uvs is not None else (0.0, 0.0)))
            b = 4 * i
            tris.addVertices(b, b + 1, b + 2)
            tris.addVertices(b, b + 2, b + 3)
        geom = p3d.Geom(vdata)
        geom.addPrimitive(tris)
        node = p3d.GeomNode(name)
        node.addGeom(geom)
        return node

    def _wall_quad(self, x0: float, y0: float, x1: float, y1: float, d: int) -> tuple:
        """Quad of a wall on segment ``(x0,y0)-(x1,y1)`` closing side ``d`` of a cell, seen from inside."""
        fx, fy = _heading_vec(d)  # viewer looks towards the wall
        rx, ry = fy, -fx  # viewer's right
        # order endpoints so that a goes to b along the viewer's right
        if (x1 - x0) * rx + (y1 - y0) * ry < 0:
            x0, y0, x1, y1 = x1, y1, x0, y0
        h = WALL_HEIGHT
        corners = [(x0, y0, 0.0), (x1, y1, 0.0), (x1, y1, h), (x0, y0, h)]
        c, s = math.cos(NORMAL_TILT_RAD), math.sin(NORMAL_TILT_RAD)
        normal = (-fx * c, -fy * c, s)  # inward, tilted up
        uvs = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
        return (corners, normal, uvs)

    def _face_quad(self, face: Face) -> tuple:
        r, c, d = face
        return self._wall_quad(*self.layout.face_segment((r, c), d), d)

    def _attach(self, node, sort: int, material: str):  # noqa: ANN001, ANN202
        np_ = self._root.attachNewNode(node)
        np_.setMaterial(self._materials[material], 1)
        np_.setBin("fixed", sort)
        return np_

    def _build_static(self, special: set[Face]) -> None:
        lay = self.layout
        faces = set(lay.wall_faces)
        bad = special - faces
        if bad:
            raise ValueError(f"special faces are not wall faces of the layout: {sorted(bad)[:5]}")
        plain = faces - special
        quads = []
        seen: set[Face] = set()
        for f in sorted(plain):
            if f in seen:
                continue
            r, c, d = f
            dr, dc = (0, 1) if d in (0, 2) else (1, 0)
            rr, cc = r, c
            while (rr - dr, cc - dc, d) in plain:
                rr, cc = rr - dr, cc - dc
            xs, ys = [], []
            while (rr, cc, d) in plain:
                seen.add((rr, cc, d))
                x0, y0, x1, y1 = lay.face_segment((rr, cc), d)
                xs += [x0, x1]
                ys += [y0, y1]
                rr, cc = rr + dr, cc + dc
            quads.append(self._wall_quad(min(xs), min(ys), max(xs), max(ys), d))
        if quads:
            self._attach(self._geom_node("walls", quads), 0, "white")
        w, h = lay.extent
        floor = [((0, 0, 0), (w, 0, 0), (w, h, 0), (0, h, 0))]
        ceil = [((0, 0, WALL_HEIGHT), (0, h, WALL_HEIGHT), (w, h, WALL_HEIGHT), (w, 0, WALL_HEIGHT))]
        self._attach(self._geom_node("floor", [(floor[0], (0, 0, 1), None)]), 1, "floor")
        self._attach(self._geom_node("ceiling", [(ceil[0], (0, 0, -1), None)]), 2, "ceiling")
        # Special faces: one shared vertex array; one node per style whose triangles select the
        # faces that have that style this episode (few nodes to cull, whatever the layout).
        faces = sorted(special)
        self._special_index = {f: i for i, f in enumerate(faces)}
        if faces:
            proto = self._geom_node("special", [self._face_quad(f) for f in faces], textured=True)
            for k, style in enumerate(FACE_STYLES):
                node = proto if k == 0 else proto.makeCopy()
                node.setName(f"special-{style}")
                np_ = self._attach(node, 10 + k, "green" if style == "green" else "red" if style == "red" else "white")
                if style.startswith("arrow"):
                    np_.setTexture(self._textures[style], 1)
                elif style in ("green", "red"):
                    # cues are flat, unlit colours: equally vivid on walls of any orientation
                    np_.setLightOff(1)
                    np_.setColor((*COLORS[style], 1.0), 1)
                self._style_nodes[style] = np_
            self._set_style_faces({"plain": faces})

    def _face_key(self, f: Face) -> int:
        return (f[0] * self.layout.width + f[1]) * 4 + f[2]

    def _make_output(self, name: str, size: tuple[int, int]) -> dict:
        p3d = self._p3d
        h, w = size
        fb = p3d.FrameBufferProperties()
        fb.setRgbColor(True)
        fb.setDepthBits(16)
        buf = self._engine.makeOutput(
            _pipe(), name, 0, fb, p3d.WindowProperties.size(w, h), p3d.GraphicsPipe.BFRefuseWindow
        )
        if buf is None:
            raise RuntimeError(f"Panda3D could not create a {w}x{h} offscreen buffer")
        buf.setClearColor((0.0, 0.0, 0.0, 1.0))
        tex = p3d.Texture(name)
        buf.addRenderTexture(tex, p3d.GraphicsOutput.RTMCopyRam, p3d.GraphicsOutput.RTPColor)
        lens = p3d.PerspectiveLens()
        hfov = self.fov_deg
        vfov = 2 * math.degrees(math.atan(math.tan(math.radians(hfov / 2)) * h / w))
        lens.setFov(hfov, vfov)
        lens.setNearFar(0.05, 500.0)
        cam = p3d.Camera(f"{name}-cam")
        cam.setLens(lens)
        cam_np = self._rig.attachNewNode(cam)
        dr = buf.makeDisplayRegion()
        dr.setCamera(cam_np)
        return {"buffer": buf, "texture": tex, "size": (h, w)}

    # ------------------------------------------------------------------ per episode
    def _set_style_faces(self, by_style: dict[str, list[Face]]) -> None:
        p3d = self._p3d
        for style, np_ in self._style_nodes.items():
            faces = by_style.get(style, ())
            if not faces:
                np_.stash()
                continue
            quads = np.fromiter((self._special_index[f] for f in sorted(faces)), np.uint32, len(faces))
            idx = (quads[:, None] * 4 + _QUAD_TRIS).astype(np.uint32).ravel()
            tris = p3d.GeomTriangles(p3d.Geom.UHStatic)
            tris.setIndexType(p3d.Geom.NTUint32)
            arr = tris.modifyVertices()
            arr.uncleanSetNumRows(len(idx))
            arr.modifyHandle().setData(idx.tobytes())
            geom = np_.node().modifyGeom(0)
            geom.setPrimitive(0, tris)
            np_.unstash()

    def set_face_styles(self, styles: dict[Face, str]) -> None:
        """Give the listed special faces a style (see ``FACE_STYLES``); all others become plain."""
        for f, st in styles.items():
            if f not in self._special_index:
                raise KeyError(f"face {f} was not declared special when the renderer was built")
            if st not in FACE_STYLES:
                raise ValueError(f"unknown face style {st!r}; expected one of {FACE_STYLES}")
        new = {f: styles.get(f, "plain") for f in self._special_index}
        if new == self._styles:
            return
        by_style: dict[str, list[Face]] = {}
        for f, st in new.items():
            by_style.setdefault(st, []).append(f)
        self._set_style_faces(by_style)
        self._styles = new
        self._n_colored = len(by_style.get("green", ())) + len(by_style.get("red", ()))

    def set_gates(self, gates: Iterable[tuple[Cell, Cell]]) -> None:
        """Close exactly the listed edges (pairs of adjacent floor cells) with a wall."""
        want = frozenset(self._edge(a, b) for a, b in gates)
        if want == self._active_gates:
            return
        if self._active_gates:
            self._gate_nodes[self._active_gates].stash()
        if want:
            node = self._gate_nodes.get(want)
            if node is None:
                if len(self._gate_nodes) >= 256:  # bound the cache
                    old = next(iter(self._gate_nodes))
                    if old != self._active_gates:
                        self._gate_nodes.pop(old).removeNode()
                node = self._gate_nodes[want] = self._make_gates(want)
            node.unstash()
        self._active_gates = want

    @staticmethod
    def _edge(a: Cell, b: Cell) -> tuple[Cell, Cell]:
        return (a, b) if a <= b else (b, a)

    def _make_gates(self, edges: frozenset):  # noqa: ANN202
        quads = []
        for a, b in sorted(edges):
            d_ab = next((d for d in range(4) if step(a, d) == b), None)
            if d_ab is None or not (self.layout.is_open(a) and self.layout.is_open(b)):
                raise ValueError(f"gate {(a, b)} is not an edge between adjacent floor cells")
            seg = self.layout.face_segment(a, d_ab)
            quads += [self._wall_quad(*seg, d_ab), self._wall_quad(*seg, (d_ab + 2) % 4)]
        np_ = self._attach(self._geom_node("gates", quads), 100, "white")
        np_.stash()
        return np_

    # ------------------------------------------------------------------ rendering
    def set_pose(self, x: float, y: float, heading: float) -> None:
        """Place the camera at ``(x, y)`` (camera height 1 m), looking along ``heading`` (radians)."""
        self._rig.setPosHpr(x, y, CAMERA_HEIGHT, math.degrees(heading) - 90.0, 0.0, 0.0)

    def _read(self, out: dict) -> np.ndarray:
        """The buffer's colour as a ``(H, W, 4)`` BGRA view, rows top-down (no copy)."""
        h, w = out["size"]
        return np.frombuffer(out["texture"].getRamImage(), np.uint8).reshape(h, w, 4)[::-1]

    def render(self) -> np.ndarray:
        """Render the observation: an ``(H, W, 3)`` uint8 RGB view (a fresh array)."""
        self._check_open()
        self._engine.renderFrame()
        return np.ascontiguousarray(self._read(self._obs)[:, :, 2::-1])

    def render_gray(self) -> np.ndarray:
        """Render the observation as ``(H, W, 1)`` uint8 luma (ITU-R 601 weights, exact on gray surfaces).

        While no coloured surface is shown the scene is achromatic (R = G = B everywhere) and the
        luma is the red channel itself.
        """
        self._check_open()
        self._engine.renderFrame()
        bgra = self._read(self._obs)
        if self._n_colored == 0:
            return np.ascontiguousarray(bgra[:, :, 2:3])
        px = bgra.astype(np.uint32)
        y = (px[..., 2] * 299 + px[..., 1] * 587 + px[..., 0] * 114 + 500) // 1000
        return y.astype(np.uint8)[..., None]

    def render_view(self) -> np.ndarray:
        """Render the larger first-person view (``view_size``) as an RGB uint8 array."""
        self._check_open()
        if self._view is None:
            self._view = self._make_output("view", self.view_size)
        obs_buf, view_buf = self._obs["buffer"], self._view["buffer"]
        obs_buf.setActive(False)
        view_buf.setActive(True)
        try:
            self._engine.renderFrame()
        finally:
            view_buf.setActive(False)
            obs_buf.setActive(True)
        return np.ascontiguousarray(self._read(self._view)[:, :, 2::-1])

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("the renderer is closed")

    def close(self) -> None:
        """Release the buffers and the scene (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._engine.removeAllWindows()
        finally:
            self._root.removeNode()
            self._style_nodes.clear()
            self._gate_nodes.clear()
            self._obs = self._view = None
            _LIVE.discard(self)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed
