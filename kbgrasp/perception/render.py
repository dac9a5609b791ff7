"""What the cameras deliver: a depth image through the sensor's error model, and colour when asked.

MuJoCo's offscreen renderer (``MUJOCO_GL=egl``) draws each standing camera of
:data:`kbgrasp.sim.cameras.CAMERAS` (an on-demand one when the estimator asks: :meth:`CameraRig.look`);
its depth is metric, the distance to the camera plane
(the OpenCV z). The sensor model (docs/perception.md gives the numbers and their sources)
then makes it a stereo camera's depth, all from one seeded generator:

- Gaussian error of RMS ``z^2 s / (f B)`` per pixel standing above the table, rounded to the
  1 mm depth unit;
- no depth (0) nearer than the minimum range or beyond the maximum;
- no depth in the left band ``u < f B / z`` (the left imager is the reference);
- no depth on depth edges (a neighbour more than ``edge_jump`` nearer or farther), and on
  each pixel next to one with probability ``edge_drop_extra``.

Cost (docs/perception.md, "Cost"): a software renderer (Mesa's llvmpipe) pays for every
pixel, so only the window of the full-resolution image where something stands on the table
is drawn at full resolution: a pass at 1/4 resolution over the first camera's frame finds it
(points above the table, off the robot, from the exact depth; their box grown by 3 cm), the
box projected into each camera gives its window, and the window is drawn with the camera's
frustum narrowed to it. Its pixels are the full image's pixels (tested); the
pixels outside it hold only the table, the floor and the robot, which perception removes
anyway. Only depth is needed to perceive; colour (full frame) is rendered for recordings.
The offscreen buffer has no multisampling and no shadow map (depth needs neither; both
cost several times the render on llvmpipe); the depth passes write no colour, draw no sites
(markers, nothing a camera sees) and draw each plane (the floor) as a box out past the sensor's
range (MuJoCo's plane is some 10^4 quads).

What is in the picture: everything on the table. The paper world's cutting board stands in
for the board the stroke is made on: it collides only during the stroke and hangs above the
blade meanwhile, so a board that hangs above the table is not drawn (the field world's board
lies on the table beside the foam and is drawn; the estimator tells it from the knife).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from kbgrasp.sim.cameras import CAMERAS, CameraMount
from kbgrasp.perception.known import off_robot, on_table
from kbgrasp.sim.scene import BOARD_GEOM

COARSE = 4  # the finding pass draws one pixel per COARSE x COARSE
WINDOW_MARGIN = 16  # [px] around the projected box of what the finding pass saw
FIND_GROW = 0.03  # [m] that box grown by this (what one camera sees of an object, the other may see more of)
FIND_HEIGHT = 0.004  # [m] above the table: something stands there
FIND_MAX_HEIGHT = 0.40  # [m]
NOISE_FREE_HEIGHT = 0.001  # [m] pixels no higher above the table's plane draw no depth error (sensor_depth)
BOARD_RESTS = 0.002  # [m] a board whose bottom is no higher lies on the table
PLANE_REACH_MARGIN = 1.0  # [m] a plane drawn as a box reaches this beyond the farthest point the sensor measures
PLANE_BOX_HALF = 0.1  # [m] that box's half height (below the plane)
# The perception context's tessellation of MuJoCo's primitives (the model's: 28 slices, 16
# stacks): spheres, capsules and cylinders are only the robot's, whose points are removed
# inside its boxes grown by 2 cm; 12 slices are within 1.5 mm of a 4.5 cm capsule, inside it
# (every window's depth the same bit for bit). Box faces keep the model's 4 x 4 quads: one
# quad a face moves their depth by a float's rounding (5e-7 m), enough to move which pixels
# draw the sensor's error and so every draw after (a noise realization of its own).
PERCEPTION_SLICES, PERCEPTION_STACKS, PERCEPTION_QUADS = 12, 6, 4


@dataclass(frozen=True)
class Frame:
    """One camera's picture: depth [m] (0 where the sensor gives none) in a window of the full
    image starting at pixel ``origin`` (u0, v0); colour (full frame) if rendered."""

    mount: CameraMount
    depth: np.ndarray  # (h, w) float32
    origin: tuple[int, int] = (0, 0)
    rgb: np.ndarray | None = None  # (H, W, 3) uint8

    @property
    def valid(self) -> np.ndarray:
        return self.depth > 0

    def full_depth(self) -> np.ndarray:
        """(H, W) the depth image with the window in place, 0 elsewhere."""
        s = self.mount.sensor
        out = np.zeros((s.height, s.width), dtype=np.float32)
        u0, v0 = self.origin
        h, w = self.depth.shape
        out[v0:v0 + h, u0:u0 + w] = self.depth
        return out

    def rays(self) -> np.ndarray:
        u0, v0 = self.origin
        h, w = self.depth.shape
        return pixel_rays(self.mount)[v0:v0 + h, u0:u0 + w]


_GL: list = []  # one GL context for every rig of this process


def _abstract_scene(model: mujoco.MjModel) -> mujoco.MjvScene:
    """MuJoCo's abstract scene for ``model``, room for every geom it can draw (its cost grows
    with ``maxgeom``: 2000 cost 10-18 ms a scene, as much as a perception's rendering)."""
    return mujoco.MjvScene(model, maxgeom=2 * model.ngeom + 64)


def _gl_context(width: int, height: int):
    if not _GL:
        from mujoco.rendering.classic import gl_context

        _GL.append(gl_context.GLContext(width, height))
    _GL[0].make_current()
    return _GL[0]


class CameraRig:
    """Offscreen rendering of every camera of a scene's model (one GL context per process)."""

    def __init__(self, model: mujoco.MjModel, mounts: tuple[CameraMount, ...] = CAMERAS) -> None:
        width = max(m.sensor.width for m in mounts)
        height = max(m.sensor.height for m in mounts)
        if model.vis.global_.offwidth < width or model.vis.global_.offheight < height:
            raise ValueError(f"the model's offscreen buffer is smaller than {width}x{height}")
        self.model = model
        self.mounts = mounts
        self.standing = tuple(m for m in mounts if not m.on_demand)  # drawn for every perception
        _gl_context(width, height)
        quality = model.vis.quality
        saved = (quality.offsamples, quality.shadowsize, quality.numslices, quality.numstacks,
                 quality.numquads)
        # Read when the context is made; put back after.
        quality.offsamples, quality.shadowsize = 0, 0
        quality.numslices, quality.numstacks, quality.numquads = PERCEPTION_SLICES, PERCEPTION_STACKS, PERCEPTION_QUADS
        try:
            self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        finally:
            (quality.offsamples, quality.shadowsize, quality.numslices, quality.numstacks,
             quality.numquads) = saved
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        self.context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self.scene = _abstract_scene(model)
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0  # sites are markers (a knife's centre of mass, its box centre), nothing a camera sees
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, BOARD_GEOM)
        self._held: mujoco.MjData | None = None  # the data whose depth scene stands (one capture's passes)
        self._planes: list[tuple[int, np.ndarray, np.ndarray, bool]] = []
        for mount in mounts:  # every camera's ray tables once per process, with the context (~50 ms a camera)
            ray_heights(mount)
        for mount in self.standing:  # and the finding pass's
            coarse_rays(mount)

    def rebind(self, model: mujoco.MjModel) -> bool:
        """Draw ``model`` from now on with this rig's GL resources, if it has the same kinds
        and numbers of assets (another knife of the same scene): only the meshes that differ
        are uploaded again (a new context costs more than a trial's render). False: rebuild."""
        old = self.model
        same = all(getattr(old, n) == getattr(model, n) for n in
                   ("nmesh", "ntex", "nmat", "nhfield", "nskin", "nflex", "ncam"))
        same = same and old.vis.global_.offwidth == model.vis.global_.offwidth \
            and old.vis.global_.offheight == model.vis.global_.offheight
        if not same or self.context is None:
            return False
        _gl_context(0, 0)
        for i in range(model.nmesh):
            a0, an = old.mesh_vertadr[i], old.mesh_vertnum[i]
            b0, bn = model.mesh_vertadr[i], model.mesh_vertnum[i]
            f0, fn = old.mesh_faceadr[i], old.mesh_facenum[i]
            g0, gn = model.mesh_faceadr[i], model.mesh_facenum[i]
            if an != bn or fn != gn or not np.array_equal(old.mesh_vert[a0:a0 + an], model.mesh_vert[b0:b0 + bn]) \
                    or not np.array_equal(old.mesh_face[f0:f0 + fn], model.mesh_face[g0:g0 + gn]):
                mujoco.mjr_uploadMesh(model, self.context, i)
        self.model = model
        if self.scene.maxgeom < 2 * model.ngeom + 64:  # kept when it has room (a new one costs ~1 ms)
            self.scene = _abstract_scene(model)
        self._board = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, BOARD_GEOM)
        return True

    def _board_hangs(self) -> bool:
        """The paper world's board: it hangs above the table (the field world's lies on it)."""
        if self._board < 0:
            return False
        body = self.model.geom_bodyid[self._board]
        bottom = self.model.body_pos[body][2] + self.model.geom_pos[self._board][2] - self.model.geom_size[self._board][2]
        return bool(bottom > BOARD_RESTS)

    def _update(self, data: mujoco.MjData, mount: CameraMount, depth: bool = False) -> None:
        _gl_context(0, 0)
        self.camera.fixedcamid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, mount.name)
        if self.camera.fixedcamid < 0:
            raise ValueError(f"the scene has no camera {mount.name!r}")
        if depth and self._held is data:
            # The same scene for another camera (within one capture): only the camera and the
            # planes' boxes, which stand under the camera, change (the same depth: tested).
            mujoco.mjv_updateCamera(self.model, data, self.camera, self.scene)
            self._lay_planes(mount)
            return
        self._held = None
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL.value, self.scene)
        if self.scene.ngeom >= self.scene.maxgeom:
            raise RuntimeError(f"the perception scene holds {self.scene.maxgeom} geoms, fewer than it draws")
        if self._board_hangs():
            for i in range(self.scene.ngeom):
                g = self.scene.geoms[i]
                if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid == self._board:
                    g.pos[:] = (0.0, 0.0, -100.0)  # out of every camera's view
        if depth:
            self._planes_as_boxes(mount)

    def hold(self, data: mujoco.MjData | None) -> None:
        """Keep the depth scene of ``data`` for the passes that follow (one capture: the robot,
        the knife and the table stand still); None: update it at every pass again."""
        self._held = None
        if data is not None:
            self._update(data, self.standing[0], depth=True)
            self._held = data

    def _planes_as_boxes(self, mount: CameraMount) -> None:
        """Each plane (the floor) drawn as a box whose top face is the plane, out to where the
        sensor still gives depth: MuJoCo draws an infinite plane as a grid of some 10^4 quads,
        which cost llvmpipe 3 ms a pass (as much as the rest of the scene); a box is 12
        triangles. The depth of every pixel nearer than the maximum range is the same (to a
        float's rounding, 1e-6 m; tested); beyond it the sensor gives none."""
        s = mount.sensor
        # The farthest point of depth max_range in view: the frame's corner ray.
        corner = math.hypot(1.0, 0.5 * s.width / s.focal_px, 0.5 * s.height / s.focal_px)
        reach = s.max_range * corner + PLANE_REACH_MARGIN
        self._planes = []
        for i in range(self.scene.ngeom):
            g = self.scene.geoms[i]
            if g.type != mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            axes = np.asarray(g.mat).reshape(3, 3)
            normal, pos = axes[:, 2].copy(), np.asarray(g.pos, dtype=float).copy()
            infinite = not (g.size[0] > 0 and g.size[1] > 0)
            half = (reach, reach) if infinite else (float(g.size[0]), float(g.size[1]))
            self._planes.append((i, pos, normal, infinite))
            g.type, g.dataid = mujoco.mjtGeom.mjGEOM_BOX, -1
            g.size[:] = (half[0], half[1], PLANE_BOX_HALF)
        self._lay_planes(mount)

    def _lay_planes(self, mount: CameraMount) -> None:
        """The planes' boxes placed for ``mount``: an infinite plane's (MuJoCo re-centres its
        grid as it likes) centred under the camera, a finite one's on its own extent."""
        for i, pos, normal, infinite in self._planes:
            if infinite:
                offset = np.asarray(mount.pos) - pos
                pos = pos + offset - (offset @ normal) * normal
            self.scene.geoms[i].pos[:] = pos - PLANE_BOX_HALF * normal

    def _window(self, mount: CameraMount, u0: int, v0: int, w: int, h: int, scale: int) -> mujoco.MjrRect:
        """Narrow the camera's frustum to pixels [u0, u0 + w*scale) x [v0, v0 + h*scale)."""
        s = mount.sensor
        f = s.focal_px
        for eye in self.scene.camera:
            near = eye.frustum_near
            left, right = near * (u0 - 0.5 * s.width) / f, near * (u0 + w * scale - 0.5 * s.width) / f
            eye.frustum_top = near * (0.5 * s.height - v0) / f
            eye.frustum_bottom = near * (0.5 * s.height - (v0 + h * scale)) / f
            eye.frustum_center = 0.5 * (left + right)
            eye.frustum_width = 0.5 * (right - left)
        return mujoco.MjrRect(0, 0, w, h)

    def true_depth(self, data: mujoco.MjData, mount: CameraMount, window: tuple[int, int, int, int] | None = None,
                   scale: int = 1) -> np.ndarray:
        """The exact depth [m] of the window (u0, v0, w, h) in pixels of ``scale`` full pixels
        (default: the full frame)."""
        return self._read_depth(self._draw_depth(data, mount, window, scale))

    def _draw_depth(self, data: mujoco.MjData, mount: CameraMount, window: tuple[int, int, int, int] | None = None,
                    scale: int = 1) -> mujoco.MjrRect:
        """Hand the window's depth pass to the renderer (it rasterizes in its own thread from
        the flush on); :meth:`_read_depth` waits for it and reads it."""
        s = mount.sensor
        u0, v0, w, h = window or (0, 0, s.width // scale, s.height // scale)
        self._update(data, mount, depth=True)
        # This rig's offscreen buffer again: another rig of the process (made or freed since) binds its own.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        rect = self._window(mount, u0, v0, w, h, scale)
        self._segment(True)  # flat colours: nothing of the lighting is computed (as mujoco.Renderer's depth)
        from OpenGL import GL  # after the context is made: it picks PyOpenGL's platform (EGL)

        GL.glColorMask(GL.GL_FALSE, GL.GL_FALSE, GL.GL_FALSE, GL.GL_FALSE)  # depth only: no colour written
        try:
            mujoco.mjr_render(rect, self.scene, self.context)
        finally:
            GL.glColorMask(GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE)
            self._segment(False)
        GL.glFlush()  # llvmpipe starts rasterizing here, not when the pixels are read
        return rect

    def _read_depth(self, rect: mujoco.MjrRect) -> np.ndarray:
        buffer = np.empty((rect.height, rect.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, buffer, rect, self.context)
        return _metric_depth(np.flipud(buffer), self.model)

    def _segment(self, on: bool) -> None:
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = on

    def rgb(self, data: mujoco.MjData, mount: CameraMount) -> np.ndarray:
        """The full-frame colour image (H, W, 3)."""
        s = mount.sensor
        self._update(data, mount)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self.context)
        rect = self._window(mount, 0, 0, s.width, s.height, 1)
        mujoco.mjr_render(rect, self.scene, self.context)
        buffer = np.empty((s.height, s.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buffer, None, rect, self.context)
        return np.flipud(buffer).copy()

    def find_objects(self, data: mujoco.MjData) -> np.ndarray | None:
        """(2, 3) world box of what stands on the table (off the robot), from one pass at
        1/COARSE resolution of each standing camera in turn until one sees something; None if none does."""
        for mount in self.standing:
            coarse = self.true_depth(data, mount, scale=COARSE)
            rays = coarse_rays(mount)[:coarse.shape[0], :coarse.shape[1]]
            pos = mount.world_from_camera[:3, 3]
            height = pos[2] + coarse * rays[..., 2]  # the height first: most pixels are the table or the floor
            above = (height > FIND_HEIGHT) & (height < FIND_MAX_HEIGHT)
            pts = pos + coarse[above][:, None] * rays[above]
            pts = pts[on_table(pts)]
            pts = pts[off_robot(pts)]
            if len(pts):
                return np.array([pts.min(axis=0) - FIND_GROW, pts.max(axis=0) + FIND_GROW])
        return None

    def find_window(self, data: mujoco.MjData, mount: CameraMount,
                    box: np.ndarray | None = None) -> tuple[int, int, int, int] | None:
        """(u0, v0, w, h) of the full image where something stands on the table, or None:
        ``box`` (default :meth:`find_objects`) projected, grown by WINDOW_MARGIN."""
        box = self.find_objects(data) if box is None else box
        if box is None:
            return None
        corners = np.array([[box[i, 0], box[j, 1], box[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        return window_of(mount, corners)

    def capture(self, data: mujoco.MjData, rng: np.random.Generator, rgb: bool = False) -> list[Frame]:
        """Every standing camera's picture; the sensor's error drawn from ``rng`` (camera by camera,
        in order). Without colour, each camera's sensor model runs while the next camera's window
        rasterizes. With colour, the on-demand cameras' frames too: their colour, no depth
        (:meth:`look` draws their depth when the estimator asks)."""
        held = self._held is data  # the caller holds it (kbgrasp.perception.perceive_frames: and the look after)
        self.hold(data)
        try:
            return self._capture(data, rng, rgb)
        finally:
            self.hold(data if held else None)

    def _capture(self, data: mujoco.MjData, rng: np.random.Generator, rgb: bool) -> list[Frame]:
        standing = self.standing
        box = self.find_objects(data)
        windows = [None if box is None else self.find_window(data, mount, box) for mount in standing]
        colours = [self.rgb(data, mount) if rgb else None for mount in standing]
        if rgb:
            self.hold(data)  # the colour passes updated the scene for themselves
        frames: list[Frame | None] = [None] * len(standing)
        exact: np.ndarray | None = None  # the last window read, not yet through the sensor model
        last = -1
        for i, (mount, window) in enumerate(zip(standing, windows)):
            if window is None:
                frames[i] = Frame(mount, np.zeros((0, 0), dtype=np.float32), (0, 0), colours[i])
                continue
            rect = self._draw_depth(data, mount, window)
            if exact is not None:
                frames[last] = self._sensed(exact, standing[last], windows[last], rng, colours[last])
            exact, last = self._read_depth(rect), i
        if exact is not None:
            frames[last] = self._sensed(exact, standing[last], windows[last], rng, colours[last])
        if rgb:
            frames += [Frame(m, np.zeros((0, 0), dtype=np.float32), (0, 0), self.rgb(data, m))
                       for m in self.mounts if m.on_demand]
            self.hold(data)  # the colour passes updated the scene for themselves
        return frames  # type: ignore[return-value]

    def look(self, data: mujoco.MjData, mount: CameraMount, corners: np.ndarray, rng: np.random.Generator,
             colour: np.ndarray | None = None) -> Frame | None:
        """``mount``'s picture of the window where ``corners`` (N, 3, world) project, grown by
        WINDOW_MARGIN (an on-demand camera, asked by the estimator); None if they are not in view."""
        window = window_of(mount, corners)
        if window is None:
            return None
        exact = self._read_depth(self._draw_depth(data, mount, window))
        return self._sensed(exact, mount, window, rng, colour)

    def _sensed(self, exact: np.ndarray, mount: CameraMount, window: tuple[int, int, int, int],
                rng: np.random.Generator, colour: np.ndarray | None) -> Frame:
        return Frame(mount, sensor_depth(exact, mount, rng, window[0], window[1]), window[:2], colour)

    def close(self) -> None:
        if self.context is not None:
            _gl_context(0, 0)
            self.context.free()
            self.context = None


def window_of(mount: CameraMount, corners: np.ndarray) -> tuple[int, int, int, int] | None:
    """(u0, v0, w, h) of the full image where world points ``corners`` (N, 3) project, grown by
    WINDOW_MARGIN and clipped to the image; the full frame if one is behind the camera; None if
    none of the window is in the image."""
    s = mount.sensor
    uv, z = mount.project(corners)
    if (z <= 0).any():
        return 0, 0, s.width, s.height
    u0 = max(0, int(np.floor(uv[:, 0].min())) - WINDOW_MARGIN)
    v0 = max(0, int(np.floor(uv[:, 1].min())) - WINDOW_MARGIN)
    u1 = min(s.width, int(np.ceil(uv[:, 0].max())) + WINDOW_MARGIN)
    v1 = min(s.height, int(np.ceil(uv[:, 1].max())) + WINDOW_MARGIN)
    if u1 <= u0 or v1 <= v0:
        return None
    return u0, v0, u1 - u0, v1 - v0


def _metric_depth(buffer: np.ndarray, model: mujoco.MjModel) -> np.ndarray:
    """OpenGL's reversed-z depth buffer to metres along the camera axis (as mujoco.Renderer does)."""
    extent = model.stat.extent
    znear, zfar = np.float32(model.vis.map.znear * extent), np.float32(model.vis.map.zfar * extent)
    c_coef = -(zfar + znear) / (zfar - znear)
    d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
    c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
    d_coef = np.float32(-0.5) * d_coef
    return (d_coef / (buffer.astype(np.float64) + c_coef)).astype(np.float32)


def sensor_depth(depth: np.ndarray, mount: CameraMount, rng: np.random.Generator, u0: int = 0,
                 v0: int = 0) -> np.ndarray:
    """The rendered (exact) depth as the stereo sensor would give it; 0 = no depth.
    ``(u0, v0)``: the window's first pixel in the full image (for the left band and the rays).

    The error is drawn only where it can matter: at pixels whose exact point stands more than
    NOISE_FREE_HEIGHT above the table's plane (a pixel on the table or below it, the floor,
    never reaches the estimate: the cloud keeps points 3 sigma + 3 mm above the table, 6 sigma
    or more of such a pixel's height error; most of a window is table, and the draws are most
    of the model's cost). The pixels next to a depth edge draw their chance to be dropped in turn."""
    s = mount.sensor
    z = np.asarray(depth, dtype=np.float32)  # read only below
    h, w = z.shape
    rz = ray_heights(mount)[v0:v0 + h, u0:u0 + w]
    height = z * rz
    height += np.float32(mount.world_from_camera[2, 3])
    lifted = np.flatnonzero(height > np.float32(NOISE_FREE_HEIGHT))
    zl = z.ravel()[lifted]
    noise = rng.standard_normal(len(lifted), dtype=np.float32)
    noise *= np.asarray(s.depth_rms(zl), dtype=np.float32)
    noise += zl
    noisy = z.copy()
    noisy.ravel()[lifted] = noise
    noisy /= np.float32(s.depth_unit)
    np.round(noisy, out=noisy)
    noisy *= np.float32(s.depth_unit)
    valid = (z >= s.min_range) & (z <= s.max_range)
    if u0 < s.left_band_px(s.min_range):  # a window right of the widest band (at the minimum range) has none
        cols = u0 + np.arange(z.shape[1], dtype=np.float32)[None, :]
        valid &= cols >= s.left_band_px(np.maximum(z, np.float32(1e-6)))
    edge = _depth_edges(z, s.edge_jump)
    near_edge = np.flatnonzero(_dilate(edge) & ~edge)
    valid &= ~edge
    valid.ravel()[near_edge[rng.random(len(near_edge), dtype=np.float32) < s.edge_drop_extra]] = False
    noisy[~valid] = 0.0
    return noisy


def _depth_edges(z: np.ndarray, jump: float) -> np.ndarray:
    edge = np.zeros(z.shape, dtype=bool)
    dx = np.abs(np.diff(z, axis=1)) > jump
    dy = np.abs(np.diff(z, axis=0)) > jump
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    return edge


def _dilate(mask: np.ndarray) -> np.ndarray:
    out = mask.copy()
    out[1:, :] |= mask[:-1, :]
    out[:-1, :] |= mask[1:, :]
    out[:, 1:] |= mask[:, :-1]
    out[:, :-1] |= mask[:, 1:]
    return out


_RAYS: dict[tuple, np.ndarray] = {}


def pixel_rays(mount: CameraMount) -> np.ndarray:
    """(H, W, 3) float32: the world-frame direction of each pixel centre's ray, scaled so that
    a point at depth z (the OpenCV z) is ``camera position + z * ray``."""
    key = (mount.name, mount.pos, mount.target, mount.sensor)
    rays = _RAYS.get(key)
    if rays is None:
        s, k = mount.sensor, mount.intrinsics
        u, v = np.meshgrid(np.arange(s.width) + 0.5, np.arange(s.height) + 0.5)
        cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
        rays = _RAYS[key] = (cam @ mount.world_from_camera[:3, :3].T).astype(np.float32)
    return rays


def flat_rays(mount: CameraMount) -> np.ndarray:
    """(H * W, 3) :func:`pixel_rays` by the pixel's index v * W + u (contiguous, cached)."""
    return pixel_rays(mount).reshape(-1, 3)


def ray_heights(mount: CameraMount) -> np.ndarray:
    """(H, W) the world z of each pixel's ray (contiguous, cached): a pixel at depth z lies at
    height camera z + z * ray_heights."""
    key = ("z", mount.name, mount.pos, mount.target, mount.sensor)
    heights = _RAYS.get(key)
    if heights is None:
        heights = _RAYS[key] = np.ascontiguousarray(pixel_rays(mount)[..., 2])
    return heights


def coarse_rays(mount: CameraMount) -> np.ndarray:
    """The rays of the finding pass's pixel centres (contiguous, cached)."""
    key = ("coarse", mount.name, mount.pos, mount.target, mount.sensor)
    rays = _RAYS.get(key)
    if rays is None:
        rays = _RAYS[key] = np.ascontiguousarray(pixel_rays(mount)[COARSE // 2::COARSE, COARSE // 2::COARSE])
    return rays


def point_cloud(frame: Frame, mask: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) world points of the frame's valid pixels (and of ``mask``), pixel centres back-projected."""
    keep = frame.valid if mask is None else frame.valid & mask
    z = frame.depth[keep][:, None].astype(np.float64)
    return frame.mount.world_from_camera[:3, 3] + z * frame.rays()[keep]
