"""The renderer: a world and a camera in, RGB + depth + instance ids out.

    result = render(world, camera, RenderSettings(light=(0.3, 0.2, 0.93)))
    result.rgb           # (H, W, 3) uint8
    result.depth         # (H, W) float32, optical-frame Z in metres, 0 = nothing hit
    result.instance_ids  # (H, W) int32, world.objects[id] is the object; 0 = background

Pipeline: every primitive is cut into the planar faces that face the camera
(:func:`detservo.scene.primitives.faces_of`), each face is z-buffered into the image
(:class:`detservo.scene.raster.ZBuffer`), and the face id buffer is turned into
colours by a palette of shaded face colours

    colour = albedo * (ambient + (1 - ambient) * max(0, n . l))

(n the face's outward normal, l the unit direction towards the light, both world
frame). Textured plates are warped into their pixels by a homography. Pixels where
nothing was hit show the settings' background image (or colour).

Settings with ``lights`` (a tuple of (direction, RGB colour) pairs), or a world whose
primitives carry a ``surface``, are shaded per pixel instead:

    colour = albedo(p) * (ambient * ambient_colour + sum_k c_k max(0, n . l_k))

with the shade (RGB, the lights' colours c_k) per face, or on spheres and cylinder
mantles per pixel from the true surface normal where the pixel's ray meets the exact
solid (smooth shading), and the albedo per pixel: the face's colour, or its
primitive's surface texture at the pixel's surface point p (back-projected from the
depth buffer; :mod:`detservo.scene.surfaces`). Without
``lights`` the one ``light`` has colour (1 - ambient) (1, 1, 1), the formula above.

A camera with distortion is rendered as a larger pinhole image (same fx, fy) that
covers the distorted field of view, then resampled with the distortion map
(``cv2.remap``; nearest-neighbour for depth and ids, so labels taken from the ids
stay the boxes of the distorted instance masks).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from detservo.geometry.camera import Camera
from detservo.scene.primitives import (
    BOX_FACES,
    BOX_NORMALS,
    Box,
    Cylinder,
    Sphere,
    cylinder_geometry,
    faces_of,
    primitive_points,
    sphere_geometry,
)
from detservo.scene.raster import NEAR, ZBuffer
from detservo.scene.surfaces import (
    MANTLE,
    MAPPINGS,
    SPHERE,
    Surface,
    face_codes,
    surface_albedo,
    texture_coordinates,
)
from detservo.scene.world import World


@dataclass
class RenderSettings:
    """Lighting and background. ``light``: direction towards the light (world, any length).

    ``lights``: ((direction, RGB colour), ...) replacing ``light`` when given;
    ``ambient_colour`` tints the ambient term; ``photos``: the photo bank (P, S, S, 3)
    uint8 of photo surfaces (module doc). ``distortion_step``: the lens map is computed
    every that many pixels and interpolated bilinearly in between (1: at every pixel).
    """

    light: tuple[float, float, float] = (0.35, 0.25, 0.9)
    ambient: float = 0.45
    background: np.ndarray | tuple[int, int, int] = (70, 70, 75)  # RGB image (H, W, 3) or colour
    lights: tuple = ()
    ambient_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    photos: np.ndarray | None = field(default=None, repr=False)
    distortion_step: int = 1


@dataclass
class RenderResult:
    rgb: np.ndarray
    depth: np.ndarray
    instance_ids: np.ndarray
    camera: Camera
    # label bookkeeping, in the pinhole canvas (= the image when there is no distortion):
    silhouettes: dict[int, np.ndarray] = field(default_factory=dict)  # instance -> (N, 2) px
    canvas_ids: np.ndarray | None = None
    canvas_offset: tuple[int, int] = (0, 0)  # canvas pixel = image pinhole pixel + offset


def render(world: World, camera: Camera, settings: RenderSettings | None = None) -> RenderResult:
    """Render ``world`` seen by ``camera`` (see module doc)."""
    settings = settings or RenderSettings()
    if camera.has_distortion:
        return _render_distorted(world, camera, settings)
    return _render_pinhole(
        world, camera, settings, camera.width, camera.height, camera.cx, camera.cy, (0, 0)
    )


class _Compiled:
    """The world's primitives as arrays: boxes vectorised, others kept as objects."""

    def __init__(self, world: World):
        prims = world.primitives
        # per-pixel primitives (a surface, or curved: smooth shading), id k + 1 for entry k
        self.surfaces: list = []  # their Surface, or None (the flat colour)
        self.surface_prims: list = []
        boxes = [p for p in prims if isinstance(p, Box)]
        self.others = [p for p in prims if not isinstance(p, Box)]
        self.n_boxes = len(boxes)
        if boxes:
            V = np.stack([b.vertices() for b in boxes])  # (Nb, 8, 3)
            R = np.stack([b.T_world[:3, :3] for b in boxes])
            self.box_normals = np.einsum("fj,bij->bfi", BOX_NORMALS, R)  # (Nb, 6, 3)
            self.box_faces = V[:, np.array(BOX_FACES)]  # (Nb, 6, 4, 3)
            self.box_offsets = np.einsum("bfi,bfi->bf", self.box_normals, self.box_faces[:, :, 0])
            self.box_colours = np.array([b.colour for b in boxes], dtype=float)
            self.box_instance_array = np.array([b.instance for b in boxes], dtype=np.int64)
            self.box_surface = np.array([self._surface_id(b) for b in boxes], dtype=np.int64)
            centres = V.mean(axis=1)
            radii = np.linalg.norm(V - centres[:, None], axis=2).max(axis=1)
        else:
            centres, radii = np.zeros((0, 3)), np.zeros(0)
        self.other_surface = [self._surface_id(p) for p in self.others]
        oc, orad = [], []
        for p in self.others:
            pts = primitive_points(p)
            c = pts.mean(axis=0)
            oc.append(c)
            orad.append(np.linalg.norm(pts - c, axis=1).max())
        self.centres = np.concatenate([centres, np.array(oc).reshape(-1, 3)])
        self.radii = np.concatenate([radii, np.array(orad)])
        self.version = world.version
        self.surface_frames = np.stack(
            [np.eye(4)] + [p.T_world for p in self.surface_prims]
        )  # (S + 1, 4, 4); row 0: no surface
        self.surface_mapping = np.array([0] + [_mapping(p) for p in self.surface_prims])
        self.surface_radius = np.array(
            [0.0] + [float(getattr(p, "radius", 0.0)) for p in self.surface_prims]
        )
        self.textured = np.array([False] + [x is not None for x in self.surfaces])
        blank = Surface("flat", (0.0, 0.0, 0.0))  # stands in for None (never looked up)
        self.surface_table = [blank if x is None else x for x in self.surfaces]

    def _surface_id(self, prim) -> int:
        if getattr(prim, "surface", None) is None and not isinstance(prim, Cylinder | Sphere):
            return 0
        self.surfaces.append(prim.surface)
        self.surface_prims.append(prim)
        return len(self.surfaces)


def _mapping(prim) -> int:
    if isinstance(prim, Sphere):
        return MAPPINGS.index("spherical")
    if isinstance(prim, Cylinder):
        return MAPPINGS.index("cylindrical")
    return MAPPINGS.index("planar")


def _compiled(world: World) -> _Compiled:
    c = getattr(world, "_compiled_cache", None)
    if c is None or c.version != world.version:
        c = _Compiled(world)
        world._compiled_cache = c
    return c


def _visible_spheres(centres_cam, radii, width, height, fx, fy, cx, cy) -> np.ndarray:
    """Bounding spheres (camera frame) that may intersect the view frustum."""
    planes = np.array(
        [[fx, 0.0, cx], [-fx, 0.0, width - cx], [0.0, fy, cy], [0.0, -fy, height - cy]]
    )
    planes /= np.linalg.norm(planes, axis=1, keepdims=True)
    dist = centres_cam @ planes.T
    return (centres_cam[:, 2] + radii > NEAR) & (dist > -radii[:, None] - 1e-3).all(axis=1)


def _render_pinhole(world, camera, settings, width, height, cx, cy, offset) -> RenderResult:
    T_cw = camera.T_camera_world
    R, t = T_cw[:3, :3], T_cw[:3, 3]
    eye = camera.position
    zb = ZBuffer(width, height, camera.fx, camera.fy, cx, cy)
    light = np.asarray(settings.light, dtype=float)
    light = light / np.linalg.norm(light)
    ambient = float(settings.ambient)
    bg = settings.background
    bg_image = isinstance(bg, np.ndarray)
    colours = [np.zeros(3) if bg_image else np.asarray(bg, float) / 255.0]
    instances = [0]
    textured = []
    labelled = world.labelled_instances()
    hull_points: dict[int, list[np.ndarray]] = {}
    comp = _compiled(world)
    visible = _visible_spheres(
        comp.centres @ R.T + t, comp.radii, width, height, camera.fx, camera.fy, cx, cy
    )
    per_pixel = bool(settings.lights) or bool(comp.textured.any())
    # per face, for per-pixel shading: world normal, albedo, surface id (row 0: background)
    face_normals = [np.zeros((1, 3))]
    face_albedo = [np.asarray(colours[0], float).reshape(1, 3)]
    face_surface = [np.zeros(1, np.int64)]

    def record(normals_w, albedo, surface):
        if per_pixel:
            normals_w = np.asarray(normals_w, float).reshape(-1, 3)
            k = len(normals_w)
            face_normals.append(normals_w)
            face_albedo.append(np.broadcast_to(np.asarray(albedo, float), (k, 3)))
            face_surface.append(np.broadcast_to(np.asarray(surface, np.int64), (k,)))

    def emit(P, n_cam, colour, instance, n_world=None, albedo=None, surface=0):
        fid = len(colours)
        uv = zb.draw(P, n_cam, fid)
        if uv is None:
            return None, fid
        colours.append(colour)
        instances.append(instance)
        record(n_world, albedo, surface)
        if instance in labelled:
            hull_points.setdefault(instance, []).append(uv)
        return uv, fid

    def emit_batch(P, n_cam, cols, insts, n_world=None, albedo=None, surface=0):
        """Draw k faces of m vertices each, colours (k, 3), instance ids (k,)."""
        first = len(colours)
        uvs = zb.draw_batch(P, n_cam, first)
        colours.extend(cols)
        instances.extend(insts)
        record(n_world, albedo, surface)
        for uv, inst in zip(uvs, insts, strict=True):
            if uv is not None and inst in labelled:
                hull_points.setdefault(inst, []).append(uv)

    def emit_quads(quads, normals, colour, instance, surface):
        """Draw one primitive's quads (world frame, normals (k, 3)), shaded by the light."""
        shades = ambient + (1.0 - ambient) * np.maximum(0.0, normals @ light)
        emit_batch(
            quads @ R.T + t,
            normals @ R.T,
            shades[:, None] * colour,
            [instance] * len(quads),
            normals,
            colour,
            surface,
        )

    nb = comp.n_boxes
    vis_boxes = np.flatnonzero(visible[:nb])
    if len(vis_boxes):
        normals = comp.box_normals[vis_boxes]
        front = normals @ eye - comp.box_offsets[vis_boxes] > 0
        jb, kf = np.nonzero(front)
        if len(jb):
            boxes = vis_boxes[jb]
            shade = ambient + (1.0 - ambient) * np.maximum(0.0, normals[jb, kf] @ light)
            emit_batch(
                comp.box_faces[boxes, kf] @ R.T + t,
                normals[jb, kf] @ R.T,
                shade[:, None] * comp.box_colours[boxes],
                comp.box_instance_array[boxes].tolist(),
                normals[jb, kf],
                comp.box_colours[boxes],
                comp.box_surface[boxes],
            )
    for i in np.flatnonzero(visible[nb:]):
        prim = comp.others[i]
        sid = comp.other_surface[i]
        if isinstance(prim, Sphere):
            colour = np.asarray(prim.colour)
            for quads, normals in sphere_geometry(prim, eye, camera.fx):
                emit_quads(quads, normals, colour, prim.instance, sid)
            continue
        if isinstance(prim, Cylinder):
            quads, normals, cap, cap_normal = cylinder_geometry(prim, eye, camera.fx)
            colour = np.asarray(prim.colour)
            if len(quads):
                emit_quads(quads, normals, colour, prim.instance, sid)
            if cap is not None:
                sh = ambient + (1.0 - ambient) * max(0.0, float(cap_normal @ light))
                emit(
                    cap @ R.T + t,
                    R @ cap_normal,
                    sh * colour,
                    prim.instance,
                    cap_normal,
                    colour,
                    sid,
                )
            continue
        for face in faces_of(prim, eye, camera.fx):
            P = face.vertices @ R.T + t
            sh = ambient + (1.0 - ambient) * max(0.0, float(face.normal @ light))
            uv, fid = emit(
                P,
                R @ face.normal,
                sh * np.asarray(face.colour),
                face.instance,
                face.normal,
                face.colour,
                0 if face.texture is not None else sid,
            )
            if (
                uv is not None
                and face.texture is not None
                and len(uv) == 4
                and P[:, 2].min() >= NEAR
            ):
                textured.append((fid, uv, sh, face.texture))
    if per_pixel:
        shades = face_shades(np.concatenate(face_normals), settings)
        shades[0] = 1.0
        rgb = _shade_pixels(
            zb,
            camera.T_world_camera,
            shades,
            np.concatenate(face_albedo),
            np.concatenate(face_surface),
            np.concatenate(face_normals),
            comp,
            settings,
        )
        textured = [(fid, uv, shades[fid].astype(np.float32), tex) for fid, uv, _, tex in textured]
    else:
        palette = np.zeros((len(colours), 4), np.uint8)
        palette[:, :3] = np.clip(np.round(np.asarray(colours) * 255.0), 0, 255)
        rgba = np.take(palette.view(np.uint32).reshape(-1), zb.face_id, mode="clip")
        rgb = cv2.cvtColor(rgba.view(np.uint8).reshape(height, width, 4), cv2.COLOR_RGBA2RGB)
    for fid, uv, shade_f, tex in textured:
        _apply_texture(rgb, zb.face_id, fid, uv, shade_f, tex)
    if bg_image:
        background = (zb.face_id == 0).view(np.uint8)
        if bg.shape[:2] != (height, width):
            bg = cv2.resize(bg, (width, height), interpolation=cv2.INTER_LINEAR)
        cv2.copyTo(np.ascontiguousarray(bg, dtype=np.uint8), background, rgb)
    inst = np.take(np.asarray(instances, dtype=np.int32), zb.face_id, mode="clip")
    silhouettes = {i: np.concatenate(pts, axis=0) for i, pts in hull_points.items()}
    return RenderResult(rgb, zb.depth(), inst, camera, silhouettes, inst, offset)


def face_shades(normals: np.ndarray, settings: RenderSettings) -> np.ndarray:
    """RGB shade factors (k, 3) of faces with world normals ``normals`` (k, 3):
    ambient * ambient_colour + sum_k c_k max(0, n . l_k) (module doc)."""
    ambient = float(settings.ambient)
    lights = settings.lights or ((settings.light, (1.0 - ambient,) * 3),)
    out = np.broadcast_to(ambient * np.asarray(settings.ambient_colour, float), normals.shape)
    out = out.copy()
    for direction, colour in lights:
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        out += np.maximum(0.0, normals @ d)[:, None] * np.asarray(colour, float)
    return out


def _shade_pixels(zb, T_world_camera, shades, albedo, surface, normals, comp, settings):
    """RGB uint8 of the z-buffer: albedo (the face's, or its surface's texture at the
    back-projected pixel) times the shade (module doc): the face's, or on the mantle of
    a cylinder and on a sphere the shade of the true surface normal at the pixel,
    n = (x, y, 0) / r and n = (x, y, z - r) / r in the primitive frame (smooth shading).

    A per-pixel face maps optical-frame points X to its primitive's frame by
    p = A X + b, A = R_p^T R_wc, b = R_p^T (t_wc - o_p) (R_p, o_p the primitive's
    pose, R_wc, t_wc the camera's); a pixel (u, v) of depth Z has
    X = Z ((u - cx) / fx, (v - cy) / fy, 1).
    """
    fid = zb.face_id
    h, w = fid.shape
    palette = np.zeros((len(shades), 4), np.uint8)
    palette[:, :3] = np.clip(albedo * shades * 255.0 + 0.5, 0, 255)
    rgba = np.take(palette.view(np.uint32).reshape(-1), fid, mode="clip")
    rgb = cv2.cvtColor(rgba.view(np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)
    faces = np.flatnonzero(surface)
    if len(faces) == 0:
        return rgb
    sid = surface[faces]
    R_p = comp.surface_frames[sid, :3, :3]
    o_p = comp.surface_frames[sid, :3, 3]
    R_wc, t_wc = T_world_camera[:3, :3], T_world_camera[:3, 3]
    code = face_codes(np.einsum("fji,fj->fi", R_p, normals[faces]), comp.surface_mapping[sid])
    textured = comp.textured[sid]
    curved = code >= MANTLE
    per_pixel = textured | curved
    faces, sid, R_p, o_p, code = (x[per_pixel] for x in (faces, sid, R_p, o_p, code))
    textured, curved = textured[per_pixel], curved[per_pixel]
    if len(faces) == 0:
        return rgb
    row = np.full(len(surface), -1, np.int64)
    row[faces] = np.arange(len(faces))
    A = np.einsum("fji,jk->fik", R_p, R_wc).astype(np.float32)  # (k, 3, 3)
    b = np.einsum("fji,fj->fi", R_p, t_wc - o_p).astype(np.float32)
    radius = comp.surface_radius[sid].astype(np.float32)
    flat = fid.reshape(-1)
    pix = np.flatnonzero(row[flat] >= 0)
    if len(pix) == 0:
        return rgb
    f_pix = flat[pix]
    r = row[f_pix]
    v, u = np.divmod(pix, w)
    z = np.float32(1.0) / zb.inv_depth.reshape(-1)[pix]
    x = ((u - zb.cx) * (1.0 / zb.fx)).astype(np.float32) * z
    y = ((v - zb.cy) * (1.0 / zb.fy)).astype(np.float32) * z
    Ar = A[r]
    p = Ar[:, :, 0] * x[:, None] + Ar[:, :, 1] * y[:, None] + Ar[:, :, 2] * z[:, None] + b[r]
    smooth = np.flatnonzero(curved[r])
    if len(smooth):
        rs = r[smooth]
        p[smooth] = _curved_hits(b[rs], p[smooth], radius[rs], code[rs] == SPHERE)
    alb = albedo[f_pix].astype(np.float32)
    tex = np.flatnonzero(textured[r])
    if len(tex):
        rt = r[tex]
        s, t = texture_coordinates(p[tex], code[rt], radius[rt])
        alb[tex] = surface_albedo(comp.surface_table, sid[rt] - 1, s, t, settings.photos)
    shade = shades[f_pix].astype(np.float32)
    if len(smooth):
        n = p[smooth].copy()
        sphere = code[rs] == SPHERE
        n[:, 2] = np.where(sphere, n[:, 2] - radius[rs], 0.0)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), np.float32(1e-12))
        n_world = np.einsum("nij,nj->ni", comp.surface_frames[sid[rs], :3, :3], n)
        shade[smooth] = face_shades(n_world, settings)
    out = rgb.reshape(-1, 3)
    out[pix] = np.clip(alb * shade * np.float32(255.0) + np.float32(0.5), 0, 255).astype(np.uint8)
    return rgb


def _curved_hits(o, p, radius, sphere) -> np.ndarray:
    """Where the rays from the camera centre ``o`` through the polygon points ``p`` (N, 3,
    primitive frame) first meet the true surface: the sphere |X - (0, 0, r)| = r, or the
    cylinder x^2 + y^2 = r^2. With D = p - o, X = o + s D solves a s^2 + 2 b s + c = 0,
    s = (-b - sqrt(b^2 - a c)) / a (the far root when the camera is inside)."""
    o, D = o.astype(np.float64), p.astype(np.float64) - o
    r = radius.astype(np.float64)
    oc = o.copy()
    oc[:, 2] -= np.where(sphere, r, 0.0)
    axes = np.ones((len(D), 3))
    axes[:, 2] = sphere  # the cylinder's equation has no z
    Dm, om = D * axes, oc * axes
    a = np.einsum("ij,ij->i", Dm, Dm)
    b = np.einsum("ij,ij->i", om, Dm)
    c = np.einsum("ij,ij->i", om, om) - r * r
    root = np.sqrt(np.maximum(b * b - a * c, 0.0))
    a = np.maximum(a, 1e-18)
    s = (-b - root) / a
    s = np.where(c < 0, (-b + root) / a, s)
    return (o + s[:, None] * D).astype(np.float32)


def _apply_texture(rgb, face_id, fid, uv, shade, tex) -> None:
    h, w = face_id.shape
    x0 = max(0, int(np.floor(uv[:, 0].min())))
    y0 = max(0, int(np.floor(uv[:, 1].min())))
    x1 = min(w, int(np.ceil(uv[:, 0].max())) + 1)
    y1 = min(h, int(np.ceil(uv[:, 1].max())) + 1)
    if x0 >= x1 or y0 >= y1:
        return
    mask = face_id[y0:y1, x0:x1] == fid
    if not mask.any():
        return
    th, tw = tex.shape[:2]
    src = np.array(
        [[-0.5, -0.5], [tw - 0.5, -0.5], [tw - 0.5, th - 0.5], [-0.5, th - 0.5]], np.float32
    )
    dst = (uv - (x0, y0)).astype(np.float32)
    H = cv2.getPerspectiveTransform(src, dst)
    warped = cv2.warpPerspective(
        tex, H, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    shaded = np.clip(warped.astype(np.float32) * shade, 0, 255).astype(np.uint8)
    np.copyto(rgb[y0:y1, x0:x1], shaded, where=mask[:, :, None])


@lru_cache(maxsize=8)
def _distortion_maps(width, height, fx, fy, cx, cy, dist, step=1):
    cam = Camera(width=width, height=height, fx=fx, fy=fy, cx=cx, cy=cy, dist=dist)
    gu = np.arange(0, width + step - 1 if step > 1 else width, step, dtype=float)
    gv = np.arange(0, height + step - 1 if step > 1 else height, step, dtype=float)
    uu, vv = np.meshgrid(gu, gv)
    xy = cam.undistort_pixels(np.stack([uu.ravel(), vv.ravel()], axis=1))
    mx = (fx * xy[:, 0] + cx).reshape(uu.shape)
    my = (fy * xy[:, 1] + cy).reshape(uu.shape)
    if step > 1:
        mx, my = _upsample(mx, width, height, step), _upsample(my, width, height, step)
    ox = int(np.floor(min(mx.min(), 0.0))) - 1
    oy = int(np.floor(min(my.min(), 0.0))) - 1
    cw = int(np.ceil(max(mx.max(), width - 1))) + 2 - ox
    ch = int(np.ceil(max(my.max(), height - 1))) + 2 - oy
    return (mx - ox).astype(np.float32), (my - oy).astype(np.float32), -ox, -oy, cw, ch


def _upsample(coarse: np.ndarray, width: int, height: int, step: int) -> np.ndarray:
    """Bilinear interpolation of values on the grid (k step, j step) to every pixel (H, W)."""
    u, v = np.arange(width), np.arange(height)
    ku, fu = u // step, (u % step) / step
    kv, fv = v // step, (v % step) / step
    rows = (
        coarse[kv] * (1 - fv)[:, None] + coarse[np.minimum(kv + 1, len(coarse) - 1)] * fv[:, None]
    )
    last = coarse.shape[1] - 1
    return rows[:, ku] * (1 - fu) + rows[:, np.minimum(ku + 1, last)] * fu


def _render_distorted(world, camera, settings) -> RenderResult:
    mx, my, ox, oy, cw, ch = _distortion_maps(
        camera.width,
        camera.height,
        camera.fx,
        camera.fy,
        camera.cx,
        camera.cy,
        camera.dist,
        max(1, int(settings.distortion_step)),
    )
    bg = settings.background
    if isinstance(bg, np.ndarray):
        settings = replace(settings, background=cv2.resize(bg, (cw, ch)))
    canvas = _render_pinhole(
        world, camera, settings, cw, ch, camera.cx + ox, camera.cy + oy, (ox, oy)
    )
    rgb = cv2.remap(canvas.rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    depth = cv2.remap(canvas.depth, mx, my, cv2.INTER_NEAREST)
    ids = cv2.remap(canvas.instance_ids.astype(np.float32), mx, my, cv2.INTER_NEAREST)
    ids = ids.astype(np.int32)
    return RenderResult(rgb, depth, ids, camera, canvas.silhouettes, canvas.instance_ids, (ox, oy))
