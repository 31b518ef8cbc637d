"""Marker blobs in a frame: HSV colour mask, morphological clean-up, connected components with
area gates, sub-pixel centroids. Works on a window (region of interest) or the whole frame."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

_KERNEL = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
_RING_KERNELS: dict[int, np.ndarray] = {}     # ring_px -> square dilation kernel
_DARK_OF_MEAN = 0.4                           # a pixel this much darker than a blob is dark
_DARK_BOUND = math.ceil(_DARK_OF_MEAN * 255)  # no pixel at or above this is dark next to any blob


@dataclass
class Blobs:
    centroids: np.ndarray    # (N, 2) full-frame pixel coordinates (u, v), sub-pixel
    areas: np.ndarray        # (N,) pixels
    touched: np.ndarray | None = None  # (N,) bool: something dark lies against the blob

    def __post_init__(self):
        if self.touched is None:
            self.touched = np.zeros(len(self.areas), bool)

    def __len__(self):
        return len(self.areas)


class MarkerSegmenter:
    """Finds marker-coloured blobs whose area is plausible for one marker.

    expected_area_px: area of one unoccluded marker in the image. Blobs between
    ``min_area_frac`` and ``max_area_frac`` of it are kept: a smaller one is noise or a marker the
    tether mostly hides (its centroid would be biased), a larger one is a reflection or a patch of
    the marker colour on the floor.
    """

    def __init__(self, hsv_low, hsv_high, expected_area_px: float,
                 min_area_frac: float = 0.75, max_area_frac: float = 2.5, open_mask: bool = True):
        self.low = np.array(hsv_low, dtype=np.uint8)
        self.high = np.array(hsv_high, dtype=np.uint8)
        self.expected_area_px = float(expected_area_px)
        self.min_area = max(3.0, min_area_frac * expected_area_px)
        self.max_area = max_area_frac * expected_area_px
        # Opening removes isolated noise pixels; skipped for tiny markers it would erase.
        self.open_mask = open_mask and expected_area_px >= 40

    def mask(self, bgr, return_hsv=False):
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        m = cv2.inRange(hsv, self.low, self.high)
        if self.open_mask:
            m = cv2.morphologyEx(m, cv2.MORPH_OPEN, _KERNEL)
        return (m, hsv) if return_hsv else m

    def find(self, frame, window=None) -> Blobs:
        """Blobs in frame[y0:y1, x0:x1] for window = (x0, y0, x1, y1), or in the whole frame."""
        x0 = y0 = 0
        img = frame
        if window is not None:
            x0, y0, x1, y1 = window
            img = frame[y0:y1, x0:x1]
        if img.size == 0:
            return Blobs(np.zeros((0, 2)), np.zeros(0))
        m, hsv = self.mask(img, return_hsv=True)
        n, labels, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8, ltype=cv2.CV_32S)
        areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
        keep = (areas >= self.min_area) & (areas <= self.max_area)
        if window is not None:
            # A blob cut by the window's edge (not the frame's) has a biased centroid: drop it;
            # the whole blob is seen by the window that holds it, or by the next search.
            fh, fw = frame.shape[:2]
            bx, by = stats[1:, cv2.CC_STAT_LEFT], stats[1:, cv2.CC_STAT_TOP]
            bx1, by1 = bx + stats[1:, cv2.CC_STAT_WIDTH], by + stats[1:, cv2.CC_STAT_HEIGHT]
            h, w = m.shape
            cut = (((bx == 0) & (x0 > 0)) | ((by == 0) & (y0 > 0))
                   | ((bx1 == w) & (x0 + w < fw)) | ((by1 == h) & (y0 + h < fh)))
            keep &= ~cut
        idx = np.flatnonzero(keep)
        value = cv2.extractChannel(hsv, 2) if len(idx) else None
        touched = np.array([self._touched(labels, value, stats[i + 1], i + 1) for i in idx.tolist()],
                           dtype=bool)
        c = cents[1:][idx] + (x0, y0)
        return Blobs(c.astype(float), areas[idx], touched)

    @staticmethod
    def _touched(labels, value, stat, label, ring_px: int = 2, dark_frac: float = 0.08):
        """Does something dark (the tether, a cable) lie against this blob? Its centroid is then
        biased even when the area still looks whole: the hub round a marker is bright, so dark
        pixels in a thin ring round the blob mean a cover, not the robot."""
        x, y, w, h = (int(v) for v in stat[:4])
        hh, ww = labels.shape
        xa, ya = max(0, x - ring_px), max(0, y - ring_px)
        xb, yb = min(ww, x + w + ring_px), min(hh, y + h + ring_px)
        v = value[ya:yb, xa:xb]
        # A dark pixel is darker than 0.4 x the blob's mean, which is at most DARK_BOUND: a box
        # with none under that (a marker the tether is not near) is decided with one call.
        if cv2.minMaxLoc(v)[0] >= _DARK_BOUND:
            return False
        # cv2 calls on the blob's little box: numpy's per-call cost would be most of the work.
        blob = cv2.compare(labels[ya:yb, xa:xb], label, cv2.CMP_EQ)          # 0 / 255
        kernel = _RING_KERNELS.get(ring_px)
        if kernel is None:
            kernel = _RING_KERNELS[ring_px] = np.ones((2 * ring_px + 1,) * 2, np.uint8)
        ring = cv2.subtract(cv2.dilate(blob, kernel), blob)
        n_ring = cv2.countNonZero(ring)
        if not n_ring:
            return False
        # v < t for integer v is v < ceil(t); compare against that integer exactly
        limit = math.ceil(_DARK_OF_MEAN * cv2.mean(v, mask=blob)[0])
        dark = cv2.countNonZero(cv2.bitwise_and(cv2.compare(v, limit, cv2.CMP_LT), ring))
        return dark / n_ring > dark_frac

    def find_whole(self, frame, max_regions: int = 24) -> Blobs:
        """Blobs anywhere in the frame, found cheaply: a colour mask (of every other pixel when
        the markers are big enough to survive that: a quarter of the work) picks the regions
        worth looking at by their outer contours, then each region is segmented at full
        resolution by find(), so centroids are as precise as find()'s on the whole frame.
        Falls back to find() on the whole frame when the frame is full of the marker colour."""
        h, w = frame.shape[:2]
        step = 2 if self.expected_area_px >= 60 else 1
        small = frame if step == 1 else cv2.resize(frame, (w // 2, h // 2),
                                                   interpolation=cv2.INTER_NEAREST)
        m = cv2.inRange(cv2.cvtColor(small, cv2.COLOR_BGR2HSV), self.low, self.high)
        # Outer contours are much cheaper than labelling the whole mask; they only pick regions.
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        lo = 0.25 * self.min_area / step ** 2            # generous: subsampling, noise
        hi = 2 * self.max_area / step ** 2
        regions = []
        for c in contours:
            x, y, bw, bh = cv2.boundingRect(c)
            if lo <= cv2.countNonZero(m[y:y + bh, x:x + bw]) <= hi:
                regions.append((x, y, bw, bh))
        if len(regions) > max_regions:
            return self.find(frame)
        pad = 4
        centroids, found, touched = [], [], []
        for x, y, bw, bh in regions:
            win = (max(0, step * x - pad), max(0, step * y - pad),
                   min(w, step * (x + bw) + pad), min(h, step * (y + bh) + pad))
            b = self.find(frame, win)
            centroids.append(b.centroids)
            found.append(b.areas)
            touched.append(b.touched)
        if not centroids:
            return Blobs(np.zeros((0, 2)), np.zeros(0))
        c, a, t = np.vstack(centroids), np.concatenate(found), np.concatenate(touched)
        # Neighbouring windows can overlap and see one blob twice.
        order, keep_idx = np.argsort(-a), []
        for j in order:
            if all(np.hypot(*(c[j] - c[k])) > 1.0 for k in keep_idx):
                keep_idx.append(j)
        return Blobs(c[keep_idx], a[keep_idx], t[keep_idx])


def marker_area_px(marker_radius_cm: float, px_per_cm: float) -> float:
    return math.pi * (marker_radius_cm * px_per_cm) ** 2
