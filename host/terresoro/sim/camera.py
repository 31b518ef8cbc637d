"""The simulated overhead camera: ground truth in, a BGR frame out, fast enough for every frame.

What a frame shows (Sec. III-A of the paper, Fig. 3): a textured substrate under uneven light,
obstacles (pink paper cutouts), the target (a green cross), the robot (orange hub and four limbs,
a curled limb drawn shorter, limb0 = most significant bit of the state), the four neon-blue hub
markers, a dark tether from the hub to the edge of the frame that wanders and sometimes crosses
the markers, sensor noise and, optionally, motion blur over the exposure.

Speed: everything static (substrate, light, obstacles, target) is computed once, and so are
NOISY_FRAMES noisy copies of that background (the background plus the noise tile at a random
offset each). A frame is one of them picked at random, the tether's long run drawn as a
polyline, and the robot drawn in a region of interest around it, lit and noised afresh there and
pasted in. Away from the robot the sensor noise thus repeats among NOISY_FRAMES patterns; near
it, where the localizer looks, every frame's noise is new. The frame is a fresh copy of the
noisy background (a full-frame pass, 0.7 ms at 1080p), or, with ``reuse_buffers``, one of
NOISY_FRAMES arrays the camera keeps, of which only what the last frame drawn there changed (the
tether's segments, the robot's region) is put back: the same pixels, without the full-frame pass.

World frame: x right, y up, origin at the bottom-left corner of the image, cm; pixel centre
(u, v) <-> x = (u + 0.5) / s, y = (H - v - 0.5) / s for ``s`` px per cm.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from terresoro.localize.robot import Robot, load_robot

PINK_BGR = (170, 100, 245)      # obstacle paper
GREEN_BGR = (60, 175, 40)       # target cross
TETHER_BGR = (28, 28, 32)
SUBSTRATE_BGR = (150, 165, 172)
_SHIFT = 4                      # sub-pixel drawing: coordinates in 1/16 px
_NOISE_PAD = 64
NOISY_FRAMES = 8                # noisy backgrounds precomputed: a frame starts from one, not from an add
MAX_SUBPOSES = 16               # motion blur: one sub-pose per pixel of blur, at most this many
_TETHER_N = 24                  # points on the tether's polyline
_SEGMENTS_PER_BOX = 4           # tether segments per rectangle put back in a reused frame
_S = np.linspace(0, 1, _TETHER_N)[:, None]
_BEZIER = np.hstack([(1 - _S) ** 3, 3 * (1 - _S) ** 2 * _S, 3 * (1 - _S) * _S ** 2, _S ** 3])
_TETHER_PULL = np.linspace(1, 0, _TETHER_N)[:, None] ** 2   # how much of the hub's shift each point takes


@dataclass(frozen=True)
class Lighting:
    gain: float = 1.0                 # overall brightness
    gradient: float = 0.25            # brightness ramp across the frame (fraction, +-half)
    direction_deg: float = 30.0       # which way the ramp rises (image axes)
    vignette: float = 0.2             # fraction lost in the corners
    tint_bgr: tuple = (1.0, 1.0, 1.0)  # colour of the light


class OverheadCamera:
    """``render(pose, state, ...)`` -> BGR uint8 (H, W, 3).

    robot:          Robot or path of a robot file (None: the default robot).
    obstacle_mask:  bool (H, W), rows top-down (image order), True = obstacle; or None.
    px_per_cm:      plain scale of the camera.
    size:           (W, H) in pixels.
    target_cm:      (x, y) of the green cross in world cm, or None.
    light:          Lighting, or a float gain.
    noise:          sensor noise, standard deviation in grey levels (0 = none).
    exposure_s:     exposure time; with ``motion`` given to render, the robot is blurred over it.
    spurious_cm:    [(x, y, radius_cm), ...] static patches of the marker colour on the floor
                    (a reflection, a scrap of tape) to test rejection.
    reuse_buffers:  render into arrays the camera keeps (see the module docstring): the frame
                    returned is then valid until the next ``render`` only, as with a
                    ``cv2.VideoCapture.read`` into the same array; whoever keeps one copies it.
                    The simulator's loop localizes each frame before the next is rendered.
    """

    def __init__(self, robot=None, obstacle_mask=None, px_per_cm: float = 9.40609,
                 size=(1920, 1080), target_cm=None, seed: int = 0, light=None,
                 noise: float = 3.0, exposure_s: float = 1 / 30, spurious_cm=(),
                 reuse_buffers: bool = False):
        self.robot: Robot = robot if isinstance(robot, Robot) else load_robot(robot)
        self.s = float(px_per_cm)
        self.w, self.h = int(size[0]), int(size[1])
        if obstacle_mask is not None:
            obstacle_mask = np.asarray(obstacle_mask, dtype=bool)
            if obstacle_mask.shape != (self.h, self.w):
                raise ValueError(f"obstacle_mask is {obstacle_mask.shape[1]}x{obstacle_mask.shape[0]}"
                                 f" (W x H) but the camera is {self.w}x{self.h}")
        self.obstacle_mask = obstacle_mask
        self.target_cm = target_cm
        self.spurious_cm = list(spurious_cm)
        self.noise = float(noise)
        self.exposure_s = float(exposure_s)
        self.reuse_buffers = bool(reuse_buffers)
        self.rng = np.random.default_rng(seed)
        self._frame_no = 0
        # Tether: anchored at a point on the frame edge; its wander has random phases.
        side = self.rng.integers(4)
        f = self.rng.uniform(0.2, 0.8)
        self.tether_anchor_px = [(f * self.w, -5.0), (self.w + 5.0, f * self.h),
                                 (f * self.w, self.h + 5.0), (-5.0, f * self.h)][side]
        self._tether_phase = self.rng.uniform(0, 2 * math.pi, size=3)
        self._albedo = self._make_albedo()
        self._noise_tile = self._make_noise_tile()
        self.set_light(light)
        self._visible = np.ones(self.robot.n_markers)   # per marker; None: not measured yet
        self._hidden_args = None                        # what measuring it takes (render)
        self.last_roi = (0, 0, 0, 0)
        self._geometry: dict[int, tuple] = {}
        self._static = self._drawing_constants()

    def _drawing_constants(self):
        """Sizes and colours of the robot's parts in fixed-point pixels (per camera, not frame)."""
        body, s, rb = self.robot.body, self.s, self.robot
        r = rb.marker_radius_cm * s
        g = np.arange(-math.ceil(r), math.ceil(r) + 1)
        du, dv = np.meshgrid(g, g)
        inside = du ** 2 + dv ** 2 <= r * r
        self._disc = (du[inside].astype(float), dv[inside].astype(float))
        a = lambda bgr: tuple(int(v) for v in bgr)     # noqa: E731 - a BGR colour for cv2
        return {
            "limb_w": max(2, int(round(body.limb_width_cm * s))),
            "limb_colour": a(int(0.9 * v) for v in body.colour_bgr),
            "hub_colour": a(body.colour_bgr),
            "r_hub": self._fix_len(body.hub_radius_cm * s),
            "r_m": self._fix_len(rb.marker_radius_cm * s),
            "r_occ": self._fix_len(1.5 * rb.marker_radius_cm * s),
            "marker_colour": a(rb.marker_colour_bgr),
            "markers": [(float(mx), float(my)) for mx, my in rb.markers_cm],
            "tether_colour": a(TETHER_BGR),
            "tether_w": self._tether_width(),
        }

    # ---- static parts ---------------------------------------------------------------------
    def world_to_px(self, xy_cm):
        xy = np.asarray(xy_cm, dtype=float).reshape(-1, 2)
        return np.column_stack([xy[:, 0] * self.s - 0.5, self.h - 0.5 - xy[:, 1] * self.s])

    def _make_albedo(self):
        h, w, rng = self.h, self.w, self.rng
        # Substrate texture: blotches (coarse noise, upsampled) and grain.
        coarse = cv2.resize(rng.normal(0, 1, (h // 40 + 2, w // 40 + 2)).astype(np.float32),
                            (w, h), interpolation=cv2.INTER_CUBIC)
        grain = cv2.resize(rng.normal(0, 1, (h // 3 + 1, w // 3 + 1)).astype(np.float32),
                           (w, h), interpolation=cv2.INTER_LINEAR)
        tex = 1.0 + 0.05 * coarse + 0.03 * grain
        albedo = np.empty((h, w, 3), np.float32)
        for c in range(3):
            albedo[..., c] = SUBSTRATE_BGR[c] * tex
        np.clip(albedo, 0, 255, out=albedo)
        albedo = albedo.astype(np.uint8)
        if self.obstacle_mask is not None:
            albedo[self.obstacle_mask] = PINK_BGR
        if self.target_cm is not None:
            c = self._fix(self.world_to_px(self.target_cm)[0])
            arm, thick = self._fix_len(3.0 * self.s), max(2, int(round(1.0 * self.s)))
            for dx, dy in ((arm, 0), (0, arm)):
                cv2.line(albedo, (c[0] - dx, c[1] - dy), (c[0] + dx, c[1] + dy), GREEN_BGR, thick,
                         cv2.LINE_AA, _SHIFT)
        for x, y, r in self.spurious_cm:
            c = self._fix(self.world_to_px((x, y))[0])
            cv2.circle(albedo, c, self._fix_len(r * self.s), self.robot.marker_colour_bgr, -1,
                       cv2.LINE_AA, _SHIFT)
        return albedo

    def _make_noise_tile(self):
        if self.noise <= 0:
            return None
        # Offset so that a saturating uint8 add of (background - offset) and the tile is
        # background + zero-mean noise: one fast pass instead of float arithmetic per frame.
        self._noise_offset = int(math.ceil(3 * self.noise))
        tile = self.rng.standard_normal((self.h + _NOISE_PAD, self.w + _NOISE_PAD, 3),
                                        dtype=np.float32)
        tile *= self.noise
        tile += self._noise_offset
        np.clip(tile, 0, 255, out=tile)
        return tile.astype(np.uint8)

    def set_light(self, light=None):
        """Change the lighting (recomputes the static background, ~tens of ms at 1080p)."""
        if light is None:
            light = Lighting()
        elif not isinstance(light, Lighting):
            light = Lighting(gain=float(light))
        self.light = light
        h, w = self.h, self.w
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        a = math.radians(light.direction_deg)
        ramp = ((u / w - 0.5) * math.cos(a) + (v / h - 0.5) * math.sin(a))
        r2 = ((u / w - 0.5) ** 2 + (v / h - 0.5) ** 2) * 2.0
        field = light.gain * (1.0 + light.gradient * ramp) * (1.0 - light.vignette * r2)
        light3 = np.stack([field * t for t in light.tint_bgr], axis=-1).astype(np.float32)
        # The light in 8-bit fixed point: light3 ~ light_q * scale, with the largest unit that
        # keeps the brightest pixel's light within 255 (a gain above 1 stays exact). The
        # background and the robot's region each frame are lit by it alike (_light_and_noise).
        one = max(1, min(255, int(255.0 / max(float(light3.max()), 1e-6))))
        self._light_q = np.clip(np.rint(light3 * one), 0, 255).astype(np.uint8)
        self._light_scale = 1.0 / one
        self._background = cv2.multiply(self._albedo, self._light_q, scale=self._light_scale)
        if self._noise_tile is not None:
            off = self._noise_offset
            self._background_low = cv2.subtract(self._background, (off, off, off, 0))
            self._noisy = []
            for _ in range(NOISY_FRAMES):
                oy, ox = self.rng.integers(0, _NOISE_PAD, size=2)
                self._noisy.append(cv2.add(self._background_low,
                                           self._noise_tile[oy:oy + self.h, ox:ox + self.w]))
        else:
            self._background_low = self._background
            self._noisy = [self._background]
        # reuse_buffers: per noisy background, the array frames are drawn into (made on first
        # use) and the rectangles (x0, y0, x1, y1) the last frame drawn there changed.
        self._buffers = [None] * len(self._noisy)
        self._dirty = [[] for _ in self._noisy]

    # ---- per frame -------------------------------------------------------------------------
    def render(self, pose, state: int = 0, tether: bool = True, motion=None, occlude=(),
               t_s: float | None = None):
        """One frame of the robot at pose (x_cm, y_cm, theta_deg) in curl state 0..15.

        motion:  (vx_cm_s, vy_cm_s, omega_deg_s) in the world frame, or None; blurs the robot
                 over the exposure (pose = the middle of the exposure).
        occlude: marker indices to cover with a scrap of dark cable, to hide them on purpose.
        t_s:     time for the tether's wander (default: frame count / 30).
        After the call: ``last_visible_fraction`` (per marker, 1 = fully visible) and
        ``hidden_markers`` (visible fraction below one half).
        """
        if not 0 <= int(state) <= 15:
            raise ValueError(f"state must be 0..15, got {state}")
        state = int(state)
        t = self._frame_no / 30.0 if t_s is None else float(t_s)
        self._frame_no += 1
        frame, dirty = self._blank_frame(int(self.rng.integers(len(self._noisy))))

        x, y, th_deg = (float(v) for v in pose)
        s = self.s
        centre = (x * s - 0.5, self.h - 0.5 - y * s)          # world_to_px, scalar
        tether_px = self._tether_path(centre, th_deg, t) if tether else None
        if tether_px is not None:   # the long run outside the robot's region
            pts = np.round(tether_px * 16).astype(np.int32).reshape(-1, 1, 2)
            colour = tuple(float(c) * self.light.gain for c in TETHER_BGR)
            cv2.polylines(frame, [pts], False, colour, self._tether_width(), cv2.LINE_AA, _SHIFT)
            if dirty is not None:
                dirty.extend(self._segment_boxes(tether_px, 0.5 * self._tether_width()))

        # Sub-poses over the exposure for motion blur: about one per pixel of blur.
        poses = [(x, y, th_deg)]
        blur_px = 0.0
        if motion is not None and self.exposure_s > 0:
            vx, vy, om = (float(v) for v in motion)
            half = 0.5 * self.exposure_s
            blur_px = max(math.hypot(vx, vy) * self.exposure_s * s,
                          abs(math.radians(om)) * self.exposure_s * self.robot.body.radius_cm * s)
            k = int(min(MAX_SUBPOSES, max(1, math.ceil(blur_px / 1.0))))
            if k > 1:
                fr = [-half + 2 * half * i / (k - 1) for i in range(k)]
                poses = [(x + vx * f, y + vy * f, th_deg + om * f) for f in fr]

        reach = self.robot.body.radius_cm * s + blur_px + 6
        x0, y0 = int(max(0, centre[0] - reach)), int(max(0, centre[1] - reach))
        x1, y1 = int(min(self.w, centre[0] + reach + 1)), int(min(self.h, centre[1] + reach + 1))
        self.last_roi = (x0, y0, x1, y1)
        if dirty is not None:
            dirty.append((x0, y0, x1, y1))
        if x1 <= x0 or y1 <= y0:
            self._visible = np.zeros(self.robot.n_markers)
            return frame
        rw, rh = x1 - x0, y1 - y0
        # The robot is drawn onto the unlit substrate of its region (OpenCV blends the
        # anti-aliased edges), then the region is lit and noised: light and noise act on robot
        # and floor alike, as on a real camera. Over an exposure the sub-poses' drawings are
        # averaged before the light.
        n = len(poses)
        albedo = self._albedo[y0:y1, x0:x1]
        if n == 1:
            roi = albedo.copy()
            self._draw_robot(roi, poses[0], state, (x0, y0), tether_px, occlude)
        else:
            acc = np.zeros((rh, rw, 3), np.float32)
            for p in poses:
                roi = albedo.copy()
                self._draw_robot(roi, p, state, (x0, y0), tether_px, occlude)
                cv2.accumulate(roi, acc)
            roi = cv2.convertScaleAbs(acc, alpha=1.0 / n)
        self._light_and_noise(frame, roi, (x0, y0, x1, y1))
        # What covers the markers (tether, occluders) at the last sub-pose, measured when asked.
        self._visible = None
        self._hidden_args = (poses[-1], (x0, y0), (rh, rw), tether_px, tuple(occlude))
        return frame

    def _light_and_noise(self, frame, roi, box):
        """The drawn region ``roi`` (unlit colours) lit and noised into frame[box], in 8-bit
        fixed point: roi * light, the light as ``_light_q * _light_scale`` (as the background
        was lit: where nothing was drawn the region is the background), minus the noise offset
        (saturating), plus fresh noise from the tile."""
        x0, y0, x1, y1 = box
        if self._noise_tile is None:
            cv2.multiply(roi, self._light_q[y0:y1, x0:x1], dst=frame[y0:y1, x0:x1], scale=self._light_scale)
            return
        lit = cv2.multiply(roi, self._light_q[y0:y1, x0:x1], scale=self._light_scale)
        oy, ox = self.rng.integers(0, _NOISE_PAD, size=2)
        off = self._noise_offset
        cv2.subtract(lit, (off, off, off, 0), dst=lit)
        cv2.add(lit, self._noise_tile[oy:oy + (y1 - y0), ox:ox + (x1 - x0)], dst=frame[y0:y1, x0:x1])

    def _blank_frame(self, i):
        """Noisy background i to draw a frame on, and the list to note what the frame changes in
        (None: the frame is a fresh copy, nothing to note)."""
        if not self.reuse_buffers:
            return self._noisy[i].copy(), None
        buf, clean = self._buffers[i], self._noisy[i]
        if buf is None:
            buf = self._buffers[i] = clean.copy()
        for x0, y0, x1, y1 in self._dirty[i]:
            buf[y0:y1, x0:x1] = clean[y0:y1, x0:x1]
        self._dirty[i] = []
        return buf, self._dirty[i]

    def _segment_boxes(self, pts, half_width):
        """Pixel rectangles (x0, y0, x1, y1), clipped to the frame, covering every pixel a
        polyline through pts (pixel coordinates) of that half width, anti-aliased with round
        caps, can touch: the bounding box of each run of _SEGMENTS_PER_BOX segments, padded by
        the half width and two pixels (a few boxes a little larger than the segments' own are
        cheaper to put back than one per segment)."""
        pad = half_width + 2.0
        xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()     # plain floats: 24 points
        boxes = []
        for a in range(0, len(xs) - 1, _SEGMENTS_PER_BOX):
            b = min(a + _SEGMENTS_PER_BOX, len(xs) - 1) + 1     # the run's points a..b-1
            x0 = max(0, math.floor(min(xs[a:b]) - pad))
            y0 = max(0, math.floor(min(ys[a:b]) - pad))
            x1 = min(self.w, math.ceil(max(xs[a:b]) + pad) + 1)
            y1 = min(self.h, math.ceil(max(ys[a:b]) + pad) + 1)
            if x1 > x0 and y1 > y0:
                boxes.append((x0, y0, x1, y1))
        return boxes

    @property
    def last_visible_fraction(self) -> np.ndarray:
        """Per marker of the last frame, the fraction of its disc not under the tether or an
        occluder (at the last sub-pose of a blurred frame). Measured when first asked for: the
        simulator's loop never asks, so its frames do not pay for the coverage mask."""
        if self._visible is None:
            pose, origin, shape, tether_px, occlude = self._hidden_args
            cov = np.zeros(shape, np.uint8)
            self._draw_cover(cov, 255, pose, origin, tether_px, occlude)
            self._visible = self._measure_hidden(cov, pose, origin)
        return self._visible

    @property
    def hidden_markers(self) -> tuple[int, ...]:
        return tuple(int(i) for i in np.flatnonzero(self.last_visible_fraction < 0.5))

    # ---- drawing helpers -------------------------------------------------------------------
    @staticmethod
    def _fix(pt):
        return (int(round(pt[0] * 16)), int(round(pt[1] * 16)))

    @staticmethod
    def _fix_len(v):
        return max(1, int(round(v * 16)))

    def _tether_width(self):
        return max(2, int(round(0.4 * self.s)))

    def _tether_path(self, centre, th_deg, t):
        """Pixel polyline from the hub centre to the anchor: a cubic Bezier whose first control
        point leaves the hub in a direction that swings slowly (so it crosses markers now and
        then) and whose middle sways sideways."""
        ax, ay = self.tether_anchor_px
        cx, cy = float(centre[0]), float(centre[1])
        dx, dy = ax - cx, ay - cy
        dist = math.hypot(dx, dy) or 1.0
        base = math.atan2(dy, dx)
        ph = self._tether_phase
        swing = math.radians(110) * math.sin(0.35 * t + ph[0]) + math.radians(40) * math.sin(1.1 * t + ph[1])
        lead = 8.0 * self.s
        c1 = (cx + lead * math.cos(base + swing), cy + lead * math.sin(base + swing))
        sway = (0.08 * dist) * math.sin(0.2 * t + ph[2]) / dist
        c2 = (cx + 0.6 * dx - dy * sway, cy + 0.6 * dy + dx * sway)
        ctrl = np.array([[cx, cy], c1, c2, [ax, ay]])
        return _BEZIER @ ctrl

    def _robot_geometry(self, state):
        """Body-frame points drawn for a state, as plain floats (cached: 16 states at most)."""
        g = self._geometry.get(state)
        if g is None:
            body = self.robot.body
            tips = tuple(tuple(float(v) for v in body.limb_tip_cm(limb, state)) for limb in range(4))
            g = self._geometry[state] = tips
        return g

    def _draw_robot(self, img, pose, state, origin, tether_px, occlude):
        """The robot at one pose onto ``img`` (the unlit region), with what lies on top of its
        markers: the tether and scraps of cable placed on purpose."""
        px = self._body_to_roi_px(pose, origin)
        st = self._static
        hub = px(0.0, 0.0)
        limbs = [np.array([hub, px(*tip)], np.int32) for tip in self._robot_geometry(state)]
        cv2.polylines(img, limbs, False, st["limb_colour"], st["limb_w"], cv2.LINE_AA, _SHIFT)
        cv2.circle(img, hub, st["r_hub"], st["hub_colour"], -1, cv2.LINE_AA, _SHIFT)
        for mx, my in st["markers"]:
            cv2.circle(img, px(mx, my), st["r_m"], st["marker_colour"], -1, cv2.LINE_AA, _SHIFT)
        self._draw_cover(img, st["tether_colour"], pose, origin, tether_px, occlude)

    def _body_to_roi_px(self, pose, origin):
        """Body-frame cm -> fixed-point pixels of the region whose top-left pixel is origin."""
        x, y, th_deg = pose
        s = self.s
        th = math.radians(th_deg)
        c, sn = math.cos(th), math.sin(th)
        ox, oy = origin[0] + 0.5, origin[1] - self.h + 0.5      # world_to_px minus the origin

        def px(bx, by):
            # scalar arithmetic: numpy's per-call cost would dominate at this size
            wx = x + c * bx - sn * by
            wy = y + sn * bx + c * by
            return (int(round((wx * s - ox) * 16)), int(round((-wy * s - oy) * 16)))
        return px

    def _draw_cover(self, img, colour, pose, origin, tether_px, occlude):
        """What lies on top of the markers, into img: the tether (its start moves with the robot:
        it leaves the hub centre) and the scraps of cable in ``occlude``. Drawn straight onto the
        robot's region (OpenCV blends the anti-aliased edge), and into a coverage mask when the
        hidden markers are asked for."""
        st = self._static
        if tether_px is not None:
            x, y, _ = pose
            sx = x * self.s - 0.5 - tether_px[0, 0]
            sy = self.h - 0.5 - y * self.s - tether_px[0, 1]
            fixed = tether_px - (origin[0], origin[1])
            fixed += _TETHER_PULL * (sx, sy)
            fixed = np.round(fixed[:self._tether_reach(fixed, img.shape)] * 16)
            fixed = fixed.astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [fixed], False, colour, st["tether_w"], cv2.LINE_AA, _SHIFT)
        if occlude:
            px = self._body_to_roi_px(pose, origin)
            for i in occlude:
                mx, my = st["markers"][int(i)]
                cv2.circle(img, px(mx, my), st["r_occ"], colour, -1, cv2.LINE_AA, _SHIFT)

    def _tether_reach(self, pts, shape):
        """How many of the tether's points (ROI pixels) to draw in the ROI: the run is cut where
        every later point, padded by the line's half width and its anti-aliasing, lies off the
        ROI on one side, so the segments and round caps left out would not touch a pixel of it
        (what is drawn is pixel for pixel what the whole polyline draws there)."""
        pad = 0.5 * self._static["tether_w"] + 2.0
        h, w = shape[:2]
        # off(j): points j.. all off the ROI on one side; if off(j) then off(j + 1), so scan from
        # the far end for the first j with off(j). Keep points 0..j (segment j-1 -> j is then
        # drawn up to its end cap, as it would be). Plain floats: 24 points.
        lo_x = lo_y = math.inf
        hi_x = hi_y = -math.inf
        first = None
        for j, (x, y) in zip(range(len(pts) - 1, -1, -1), reversed(pts.tolist())):
            lo_x, hi_x, lo_y, hi_y = min(lo_x, x), max(hi_x, x), min(lo_y, y), max(hi_y, y)
            if not (lo_x > w + pad or hi_x < -pad or lo_y > h + pad or hi_y < -pad):
                break
            first = j
        return len(pts) if first is None else max(2, first + 1)

    def _measure_hidden(self, cov, pose, origin):
        """Fraction of each marker's disc not covered in cov (the coverage mask of the region
        whose top-left pixel is origin)."""
        x, y, th_deg = pose
        th = math.radians(th_deg)
        c, sn = math.cos(th), math.sin(th)
        m = self.robot.markers_cm
        s = self.s
        cu = (x + c * m[:, 0] - sn * m[:, 1]) * s - 0.5 - origin[0]
        cv = self.h - 0.5 - (y + sn * m[:, 0] + c * m[:, 1]) * s - origin[1]
        du, dv = self._disc
        uu = np.round(cu[:, None] + du).astype(np.intp)       # (markers, disc pixels)
        vv = np.round(cv[:, None] + dv).astype(np.intp)
        ok = (uu >= 0) & (vv >= 0) & (uu < cov.shape[1]) & (vv < cov.shape[0])
        covered = np.zeros(ok.shape, bool)
        covered[ok] = cov[vv[ok], uu[ok]] > 127
        vis = 1.0 - covered.sum(axis=1) / du.size
        vis[~ok.any(axis=1)] = 0.0
        return vis
