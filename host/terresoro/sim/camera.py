"""The simulated overhead camera: ground truth in, a BGR frame out, fast enough for every frame.

What a frame shows (Sec. III-A of the paper, Fig. 3): a textured substrate under uneven light,
obstacles (pink paper cutouts), the target (a green cross), the robot (orange hub and four limbs,
a curled limb drawn shorter, limb0 = most significant bit of the state), the four neon-blue hub
markers, a dark tether from the hub to the edge of the frame that wanders and sometimes crosses
the markers, sensor noise and, optionally, motion blur over the exposure.

Speed: everything static (substrate, light, obstacles, target) is computed once, and so are
NOISY_FRAMES noisy copies of that background (the background plus the noise tile at a random
offset each). A frame is a copy of one of them picked at random (the only full-frame pass), the
tether's long run drawn as a polyline, and the robot drawn in a region of interest around it, lit
and noised afresh there and pasted in. Away from the robot the sensor noise thus repeats among
NOISY_FRAMES patterns; near it, where the localizer looks, every frame's noise is new.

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
NOISY_FRAMES = 8                # noisy backgrounds precomputed: a copy per frame, not an add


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
    """

    def __init__(self, robot=None, obstacle_mask=None, px_per_cm: float = 9.40609,
                 size=(1920, 1080), target_cm=None, seed: int = 0, light=None,
                 noise: float = 3.0, exposure_s: float = 1 / 30, spurious_cm=()):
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
        self.last_visible_fraction = np.ones(self.robot.n_markers)
        self.last_roi = (0, 0, 0, 0)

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
        self._light3 = np.stack([field * t for t in light.tint_bgr], axis=-1).astype(np.float32)
        lit = self._albedo * self._light3
        np.clip(lit, 0, 255, out=lit)
        self._background = lit.astype(np.uint8)
        if self._noise_tile is not None:
            self._background_low = cv2.subtract(self._background, self._noise_offset)
            self._noisy = []
            for _ in range(NOISY_FRAMES):
                oy, ox = self.rng.integers(0, _NOISE_PAD, size=2)
                self._noisy.append(cv2.add(self._background_low,
                                           self._noise_tile[oy:oy + self.h, ox:ox + self.w]))
        else:
            self._background_low = self._background
            self._noisy = [self._background]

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
        t = self._frame_no / 30.0 if t_s is None else float(t_s)
        self._frame_no += 1
        frame = self._noisy[int(self.rng.integers(len(self._noisy)))].copy()

        x, y, th_deg = (float(v) for v in pose)
        centre = self.world_to_px((x, y))[0]
        tether_px = self._tether_path(centre, th_deg, t) if tether else None
        if tether_px is not None:   # the long run outside the robot's region
            pts = np.round(tether_px * 16).astype(np.int32).reshape(-1, 1, 2)
            colour = tuple(float(c) * self.light.gain for c in TETHER_BGR)
            cv2.polylines(frame, [pts], False, colour, self._tether_width(), cv2.LINE_AA, _SHIFT)

        # Sub-poses over the exposure for motion blur.
        poses = [(x, y, th_deg)]
        blur_px = 0.0
        if motion is not None and self.exposure_s > 0:
            vx, vy, om = (float(v) for v in motion)
            half = 0.5 * self.exposure_s
            blur_px = max(math.hypot(vx, vy) * self.exposure_s * self.s,
                          abs(math.radians(om)) * self.exposure_s * self.robot.body.radius_cm * self.s)
            k = int(min(16, max(1, math.ceil(blur_px / 1.0))))
            if k > 1:
                fr = np.linspace(-half, half, k)
                poses = [(x + vx * f, y + vy * f, th_deg + om * f) for f in fr]

        reach = self.robot.body.radius_cm * self.s + blur_px + 6
        x0, y0 = int(max(0, centre[0] - reach)), int(max(0, centre[1] - reach))
        x1, y1 = int(min(self.w, centre[0] + reach + 1)), int(min(self.h, centre[1] + reach + 1))
        self.last_roi = (x0, y0, x1, y1)
        if x1 <= x0 or y1 <= y0:
            self.last_visible_fraction = np.zeros(self.robot.n_markers)
            return frame
        rw, rh = x1 - x0, y1 - y0
        layer = np.zeros((rh, rw, 3), np.float32)
        alpha = np.zeros((rh, rw), np.float32)
        cov = np.zeros((rh, rw), np.uint8)
        for p in poses:
            lay_k = np.zeros((rh, rw, 3), np.uint8)
            alp_k = np.zeros((rh, rw), np.uint8)
            cov[:] = 0
            self._draw_robot(lay_k, alp_k, cov, p, state, (x0, y0), tether_px, occlude, t)
            layer += lay_k
            alpha += alp_k
        layer *= 1.0 / len(poses)
        alpha *= 1.0 / (255.0 * len(poses))

        albedo = self._albedo[y0:y1, x0:x1].astype(np.float32)
        lit = (layer + albedo * (1.0 - alpha)[..., None]) * self._light3[y0:y1, x0:x1]
        roi = np.clip(lit, 0, 255).astype(np.uint8)
        if self._noise_tile is not None:
            oy, ox = self.rng.integers(0, _NOISE_PAD, size=2)
            roi = cv2.add(cv2.subtract(roi, self._noise_offset),
                          self._noise_tile[oy:oy + rh, ox:ox + rw])
        frame[y0:y1, x0:x1] = roi
        self._measure_hidden(cov, (x, y, th_deg), (x0, y0))
        return frame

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
        a = np.asarray(self.tether_anchor_px, dtype=float)
        c = np.asarray(centre, dtype=float)
        d = a - c
        dist = float(np.hypot(*d)) or 1.0
        base = math.atan2(d[1], d[0])
        ph = self._tether_phase
        swing = math.radians(110) * math.sin(0.35 * t + ph[0]) + math.radians(40) * math.sin(1.1 * t + ph[1])
        lead = 8.0 * self.s
        c1 = c + lead * np.array([math.cos(base + swing), math.sin(base + swing)])
        normal = np.array([-d[1], d[0]]) / dist
        c2 = c + 0.6 * d + normal * (0.08 * dist) * math.sin(0.2 * t + ph[2])
        n = 24
        s = np.linspace(0, 1, n)[:, None]
        return ((1 - s) ** 3) * c + 3 * ((1 - s) ** 2) * s * c1 + 3 * (1 - s) * s ** 2 * c2 + s ** 3 * a

    def _draw_robot(self, layer, alpha, cov, pose, state, origin, tether_px, occlude, t):
        x, y, th_deg = pose
        body, s = self.robot.body, self.s
        th = math.radians(th_deg)
        c, sn = math.cos(th), math.sin(th)
        o = np.array(origin, dtype=float)

        ox, oy = o[0] + 0.5, o[1] - self.h + 0.5      # world_to_px minus the origin, inlined

        def px(pt_body):
            # scalar arithmetic: this runs ~15 times per frame, numpy's per-call cost dominated
            wx = x + c * pt_body[0] - sn * pt_body[1]
            wy = y + sn * pt_body[0] + c * pt_body[1]
            return (int(round((wx * s - ox) * 16)), int(round((-wy * s - oy) * 16)))

        def both(draw, colour):
            draw(layer, colour)
            draw(alpha, 255)

        hub = px((0.0, 0.0))
        limb_w = max(2, int(round(body.limb_width_cm * s)))
        limb_colour = tuple(int(0.9 * v) for v in body.colour_bgr)
        for limb in range(4):
            tip = px(body.limb_tip_cm(limb, state))
            both(lambda img, col: cv2.line(img, hub, tip, col, limb_w, cv2.LINE_AA, _SHIFT), limb_colour)
        both(lambda img, col: cv2.circle(img, hub, self._fix_len(body.hub_radius_cm * s), col, -1,
                                         cv2.LINE_AA, _SHIFT), body.colour_bgr)
        r_m = self._fix_len(self.robot.marker_radius_cm * s)
        for m in self.robot.markers_cm:
            both(lambda img, col: cv2.circle(img, px(m), r_m, col, -1, cv2.LINE_AA, _SHIFT),
                 self.robot.marker_colour_bgr)
        # What lies on top of the markers: the tether, and scraps of cable placed on purpose.
        # Drawn straight onto the layer (OpenCV blends the anti-aliased edge) and into ``cov``,
        # the coverage mask that tells which markers are hidden.
        tether_colour = TETHER_BGR
        if tether_px is not None:
            # The tether's start moves with the robot (it leaves the hub centre).
            shift = np.asarray(self.world_to_px((x, y))[0]) - tether_px[0]
            w = np.linspace(1, 0, len(tether_px))[:, None] ** 2
            fixed = np.round((tether_px + shift * w - o) * 16).astype(np.int32).reshape(-1, 1, 2)
            for img, col in ((layer, tether_colour), (alpha, 255), (cov, 255)):
                cv2.polylines(img, [fixed], False, col, self._tether_width(), cv2.LINE_AA, _SHIFT)
        for i in occlude:
            mc = px(self.robot.markers_cm[int(i)])
            r_occ = self._fix_len(1.5 * self.robot.marker_radius_cm * s)
            for img, col in ((layer, tether_colour), (alpha, 255), (cov, 255)):
                cv2.circle(img, mc, r_occ, col, -1, cv2.LINE_AA, _SHIFT)

    def _measure_hidden(self, cov, pose, origin):
        """Fraction of each marker's disc not covered by the tether or an occluder."""
        x, y, th_deg = pose
        th = math.radians(th_deg)
        rot = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        centres = self.world_to_px(np.array([x, y]) + self.robot.markers_cm @ rot.T) - origin
        r = self.robot.marker_radius_cm * self.s
        vis = np.ones(len(centres))
        g = np.arange(-math.ceil(r), math.ceil(r) + 1)
        du, dv = np.meshgrid(g, g)
        inside = du ** 2 + dv ** 2 <= r * r
        du, dv = du[inside], dv[inside]
        for i, (cu, cv) in enumerate(centres):
            uu, vv = np.round(cu + du).astype(int), np.round(cv + dv).astype(int)
            ok = (uu >= 0) & (vv >= 0) & (uu < cov.shape[1]) & (vv < cov.shape[0])
            if not ok.any():
                vis[i] = 0.0
                continue
            covered = cov[vv[ok], uu[ok]] > 127
            vis[i] = 1.0 - covered.sum() / len(inside.nonzero()[0])
        self.last_visible_fraction = vis
