"""What the frame's geometry channels mean, inferred from the frame itself. Pure numpy.

- :func:`detect_normal_space`: are the given normals camera space, or world space (rotated)?
  The given normals are compared with normals derived from depth at confident pixels (flat
  neighbourhoods in both); if they disagree, a header world-to-camera matrix is tried, else the
  rotation is solved by a robust least-squares fit (weighted Kabsch/SVD with iteratively
  reweighted, annealed Cauchy weights).
- :func:`detect_depth_kind`: planar depth, radial distance or 1/Z. With a camera-space
  position pass the answer is exact; otherwise locally planar regions decide: on a plane the
  reciprocal of planar depth is an affine function of the pixel position, so its second
  differences vanish for the right interpretation only.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..settings import NORMAL_SPACES
from .camera import SKY_DEPTH, Camera

#: A pixel is "confident" when its depth normal and its given normal are both within this
#: many degrees of their 4 neighbours' (a flat neighbourhood: no silhouette, no crease).
CONFIDENT_SMOOTH_DEG = 4.0
#: Given normals whose median angle to the depth normals is below this are camera space
#: (camera-space renders measure 0.1-1 degrees here; any real rotation is far larger).
CAMERA_SPACE_MEDIAN_DEG = 8.0
#: A header or fitted rotation is accepted when its median error is below this.
FIT_ACCEPT_MEDIAN_DEG = 8.0
#: Residuals below this count as inliers in the reported fit quality.
INLIER_DEG = 10.0
#: At most this many confident pixels enter the fit (a deterministic stride over the mask).
FIT_MAX_PIXELS = 40000
#: The detections work on a decimated grid of at most this many pixels: both tests (flat
#: surfaces in depth; agreement of normals on flat surfaces) are unchanged by decimation, and
#: full resolution cost 1-3 s per 1080p frame for no better decision.
DETECT_MAX_PIXELS = 60_000
#: IRLS: Cauchy scale annealed from START to END degrees over ITERATIONS steps.
FIT_SCALE_START_DEG = 45.0
FIT_SCALE_END_DEG = 3.0
FIT_ITERATIONS = 14
#: Fewer confident pixels than this: the space is not checked (kept as given).
MIN_CONFIDENT_PIXELS = 200
#: A reflection is preferred over a rotation only when its median error is this much smaller.
REFLECTION_ADVANTAGE = 0.5
#: Pixels where depth determines the normal well ("trusted"): depth normals are compared with
#: the given ones only there. Not grazing: the depth normal within this many degrees of facing
#: the view ray (at grazing incidence a pixel's depth steps are long and one sample per pixel
#: bends the normal; the camera-space Cycles scene of issue 20 had its ground at 1.4 degrees).
TRUST_GRAZING_DEG = 75.0
#: Not at a depth edge: no second difference of 1/Z above TRUST_JUMP_REL (relative) within
#: this many pixels.
TRUST_EDGE_BAND_PX = 2
TRUST_JUMP_REL = 0.05
#: Resolved by the depth's precision: the depth normal's error predicted from the storage
#: quantum q of the depth (half or float32, detected), q f / (Z cos), below this many degrees.
#: Far and grazing surfaces of a half-float depth fail it; float32 depth passes it everywhere.
TRUST_MAX_ERROR_DEG = 2.0
#: "Prefer camera space": another space replaces it only when its median error is below this
#: fraction of the camera-space median and at least CLEARLY_BETTER_DEG smaller.
CLEARLY_BETTER_RATIO = 0.6
CLEARLY_BETTER_DEG = 4.0
#: ... or when it puts this much larger a fraction of the pixels within INLIER_DEG (a camera
#: looking along a world axis keeps the walls' normals; only the ground's differ).
CLEARLY_BETTER_INLIERS = 0.2
#: Camera space is taken without trying a rotation when its median is below
#: CAMERA_SPACE_MEDIAN_DEG and this fraction of the pixels lie within INLIER_DEG.
CAMERA_SPACE_INLIERS = 0.9
#: Camera-space normals whose median angle to depth normals (trusted pixels) is below this, and
#: that no rotation maps clearly better, are kept as camera space: the differences are shading
#: detail (bump maps) or depth noise, not a change of frame; a wrong frame (a rotated or world
#: space) measures far more. Above it, with no rotation that fits, they are rebuilt from depth.
CAMERA_SPACE_KEEP_DEG = 30.0
#: Fits with a median error above this are used but reported as poor (check the focal length).
FIT_GOOD_MEDIAN_DEG = 2.0
#: Focal length from a position pass: pairs of pixels this many pairs at most, and the relative
#: spread (interquartile range / median) of the per-pair estimates must stay below the limit.
FOCAL_PAIRS = 20000
FOCAL_SPREAD_LIMIT = 0.01
#: Depth kind: margin of a decisive triple, and of the winner's share over the runner-up's.
DEPTH_KIND_MARGIN = 2.0
#: Depth kind: relative second differences below this are float rounding, not curvature
#: (float32 depth has ~6e-8 relative precision, a second difference ~2e-7).
DEPTH_KIND_NOISE_FLOOR = 1e-6
#: Depth kind: the two raw-depth steps of a triple must agree within this factor (smooth
#: surface, no silhouette inside the triple).
DEPTH_KIND_SMOOTH_RATIO = 3.0
#: Depth kind: the winning reading needs at least this share of the decisive triples (a triple
#: is decisive when one reading's second difference is DEPTH_KIND_MARGIN times below the others).
DEPTH_KIND_MIN_SHARE = 0.6
#: Depth kind: second differences over these pixel steps (the wrong readings' curvature grows
#: with the step squared, the rounding noise does not, but long steps cross more edges); the
#: step that separates the readings best decides.
DEPTH_KIND_STEPS = (1, 4)
#: Depth kind with a camera-space position pass: relative agreement needed.
POSITION_MATCH_REL = 1e-3


@dataclass
class NormalSpace:
    """How the given normals relate to camera space. ``rotation`` maps them: n_cam = R n."""

    space: str                       # 'camera', 'world', 'unknown'
    method: str                      # how it was decided
    rotation: list | None = None     # 3x3 as nested lists (None: identity)
    median_error_deg: float | None = None
    inlier_fraction: float | None = None
    pixels: int = 0
    mirrored: bool = False
    well_determined: bool = True
    usable: bool = True              # False: the normals fit no rotation; rebuild from depth
    #: the evidence: camera-space median error and the best rotation's (degrees, trusted
    #: pixels), how many pixels were trusted and why the others were not
    camera_median_deg: float | None = None
    fit_median_deg: float | None = None
    evidence: dict = field(default_factory=dict)

    def to_dict(self):
        return asdict(self)

    def describe(self) -> str:
        q = ""
        if self.median_error_deg is not None:
            q = (f" (median error {self.median_error_deg:.2f} deg, {self.inlier_fraction:.0%} of "
                 f"{self.pixels} flat pixels within {INLIER_DEG:g} deg)")
        return f"{self.space} space: {self.method}{q}"

    def describe_evidence(self) -> str:
        """One line: what the decision rests on (``info`` shows it)."""
        e = self.evidence
        if not e:
            return ""
        bits = [f"{e.get('trusted', 0)} of {e.get('geometry', 0)} geometry pixels trusted "
                f"(left out: {e.get('grazing', 0)} grazing, {e.get('edge', 0)} near a depth "
                f"edge, {e.get('unresolved', 0)} below the depth's precision, "
                f"{e.get('not_flat', 0)} not flat)"]
        if self.camera_median_deg is not None:
            bits.append(f"as camera space {self.camera_median_deg:.2f} deg median")
        if self.fit_median_deg is not None:
            bits.append(f"best rotation {self.fit_median_deg:.2f} deg")
        return "; ".join(bits)


@dataclass
class DepthKind:
    kind: str                        # 'planar', 'radial', 'inverse'
    detected: bool                   # False: a guess
    method: str
    scores: dict = field(default_factory=dict)

    def to_dict(self):
        return asdict(self)

    def describe(self) -> str:
        how = "detected" if self.detected else "guessed"
        return f"{self.kind} ({how}: {self.method})"


# ----------------------------------------------------------------------------- helpers

def decimate(arr: np.ndarray, camera: Camera, max_pixels: int = DETECT_MAX_PIXELS):
    """``arr[::k, ::k]`` and the camera of that grid, with k the smallest stride that brings
    the image under ``max_pixels`` (k = 1: unchanged). Pixel i of the grid is pixel k*i."""
    h, w = arr.shape[:2]
    k = max(1, math.ceil(math.sqrt(h * w / max_pixels)))
    if k == 1:
        return arr, camera, 1
    from dataclasses import replace

    small = np.ascontiguousarray(arr[::k, ::k])
    cam = replace(camera, width=small.shape[1], height=small.shape[0], f_px=camera.f_px / k,
                  cx=(camera.cx - 0.5 + 0.5 * k) / k, cy=(camera.cy - 0.5 + 0.5 * k) / k)
    return small, cam, k


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product along a last axis of length 3, written out: the same sum as
    ``np.sum(a * b, axis=-1)`` ((a0 b0 + a1 b1) + a2 b2), without numpy's slow reduction over
    a short inner axis."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _unit(n: np.ndarray):
    n = np.asarray(n, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        length = np.sqrt(_dot3(n, n))
        ok = np.isfinite(length) & (length > 0.5)
        u = np.where(ok[..., None], n / np.where(ok, length, 1.0)[..., None], 0.0)
    return u, ok


def angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit vectors along the last axis."""
    dot = np.clip(_dot3(a, b), -1.0, 1.0)
    return np.degrees(np.arccos(dot))


def _smooth(u: np.ndarray, ok: np.ndarray, cos_limit: float) -> np.ndarray:
    """True where a unit-vector field agrees with all 4 neighbours within the limit."""
    h, w = ok.shape
    good = ok.copy()
    good[0, :] = good[-1, :] = False
    good[:, 0] = good[:, -1] = False
    inner = good[1:-1, 1:-1]
    c = u[1:-1, 1:-1]
    for dy, dx in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        nb = u[1 + dy:h - 1 + dy, 1 + dx:w - 1 + dx]
        nb_ok = ok[1 + dy:h - 1 + dy, 1 + dx:w - 1 + dx]
        inner &= nb_ok & (_dot3(c, nb) > cos_limit)
    return good


def confident_pixels(given_unit, given_ok, depth_normals, depth_ok) -> np.ndarray:
    """Pixels whose neighbourhood is flat in the depth normals and in the given normals."""
    cos_limit = math.cos(math.radians(CONFIDENT_SMOOTH_DEG))
    return _smooth(depth_normals, depth_ok, cos_limit) & _smooth(given_unit, given_ok, cos_limit)


def _subsample(mask: np.ndarray, limit: int) -> np.ndarray:
    idx = np.flatnonzero(mask)
    if idx.size > limit:
        idx = idx[np.linspace(0, idx.size - 1, limit).astype(np.int64)]
    return idx


def _kabsch(src, dst, w, proper: bool):
    """Rotation (det +1) or reflection (det -1) R minimising sum w |R src - dst|^2."""
    h = (src * w[:, None]).T @ dst
    u, _s, vt = np.linalg.svd(h)
    d = np.eye(3)
    det = np.linalg.det(vt.T @ u.T)
    if (proper and det < 0) or (not proper and det > 0):
        d[2, 2] = -1.0
    return vt.T @ d @ u.T


def fit_rotation(src: np.ndarray, dst: np.ndarray, *, proper: bool = True,
                 iterations: int = FIT_ITERATIONS):
    """Robust rotation fit of unit vectors: R src ~ dst. Returns (R, residual angles in deg).

    Weighted Kabsch solved by SVD, reweighted with Cauchy weights whose scale is annealed
    from FIT_SCALE_START_DEG to FIT_SCALE_END_DEG, so a minority of wrong pairs (silhouettes,
    bump-mapped shading normals) does not pull the fit.
    """
    src = np.asarray(src, np.float64)
    dst = np.asarray(dst, np.float64)
    w = np.ones(len(src))
    r = np.eye(3)
    for k in range(max(1, iterations)):
        r = _kabsch(src, dst, w, proper)
        res = angles_deg(src @ r.T, dst)
        t = k / max(1, iterations - 1)
        scale = FIT_SCALE_START_DEG * (FIT_SCALE_END_DEG / FIT_SCALE_START_DEG) ** t
        w = 1.0 / (1.0 + (res / scale) ** 2)
    res = angles_deg(src @ r.T, dst)
    return r, res


def _quality(res):
    return float(np.median(res)), float(np.mean(res < INLIER_DEG))


def _well_determined(src) -> bool:
    """Normals spread enough (not one plane) to pin all three rotation axes."""
    ev = np.linalg.eigvalsh(src.T @ src / max(1, len(src)))
    return bool(ev[1] > 0.01)


# ----------------------------------------------------------------------------- normals

def depth_quantum_rel(depth_view: np.ndarray) -> float:
    """Relative storage precision of a depth: half float's (2^-10) when every finite value is
    a half-float value (a half channel read as float32), else float32's (2^-23)."""
    z = np.asarray(depth_view)
    fin = z[np.isfinite(z)]
    if fin.size and np.all(np.abs(fin) < 65504.0):
        with np.errstate(over="ignore"):
            if np.array_equal(fin.astype(np.float16).astype(fin.dtype), fin):
                return 2.0 ** -10
    return 2.0 ** -23


def trusted_pixels(depth_view: np.ndarray, camera: Camera, depth_unit: np.ndarray,
                   depth_ok: np.ndarray):
    """Pixels where depth determines the normal well, and the counts of the others by reason.

    Trusted: geometry, not within TRUST_EDGE_BAND_PX of a depth jump, the depth normal not
    grazing (TRUST_GRAZING_DEG) and resolved by the depth's precision (TRUST_MAX_ERROR_DEG).
    """
    z = np.asarray(depth_view, np.float64)
    h, w = z.shape
    geo = np.isfinite(z) & (z > 0) & depth_ok
    # a depth edge: 1/Z is affine in the pixel position on a plane, so its second difference
    # vanishes on planes however grazing, is small on creases and large across silhouettes
    fin = np.isfinite(z) & (z > 0)
    q = np.where(fin, 1.0 / np.where(fin, z, 1.0), 0.0)
    jump = np.zeros((h, w), bool)
    for axis in (0, 1):
        qa = np.moveaxis(q, axis, 0)
        fa = np.moveaxis(fin, axis, 0)
        ja = np.moveaxis(jump, axis, 0)
        if qa.shape[0] < 3:
            continue
        sd = np.abs(qa[:-2] - 2.0 * qa[1:-1] + qa[2:])
        with np.errstate(invalid="ignore", divide="ignore"):
            ja[1:-1] |= (sd > TRUST_JUMP_REL * qa[1:-1]) | (fa[:-2] != fa[1:-1]) \
                | (fa[2:] != fa[1:-1])
    r = TRUST_EDGE_BAND_PX
    near_edge = np.zeros_like(jump)
    padded = np.pad(jump, r)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            near_edge |= padded[dy:dy + h, dx:dx + w]
    # view direction per pixel
    i = (np.arange(w, dtype=np.float64) + 0.5 - camera.cx) / camera.f_px
    jv = -(np.arange(h, dtype=np.float64) + 0.5 - camera.cy) / camera.f_px
    ray = np.stack(np.broadcast_arrays(i[None, :], jv[:, None], -np.ones((h, 1))), -1)
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    cos = np.abs(_dot3(depth_unit, ray))
    grazing = cos < math.cos(math.radians(TRUST_GRAZING_DEG))
    err = depth_quantum_rel(depth_view) * camera.f_px / np.maximum(cos, 1e-6)
    unresolved = err > math.radians(TRUST_MAX_ERROR_DEG)
    trusted = geo & ~near_edge & ~grazing & ~unresolved
    counts = {"geometry": int(geo.sum()), "edge": int((geo & near_edge).sum()),
              "grazing": int((geo & ~near_edge & grazing).sum()),
              "unresolved": int((geo & ~near_edge & ~grazing & unresolved).sum())}
    return trusted, counts


def _world_result(cand, how, med, inl, n, well, cam_med, fit_med, evidence):
    return NormalSpace("world", how, cand.tolist(), med, inl, n,
                       mirrored=bool(np.linalg.det(cand) < 0), well_determined=well,
                       camera_median_deg=cam_med, fit_median_deg=fit_med, evidence=evidence)


def detect_normal_space(normals: np.ndarray, depth_view: np.ndarray, camera: Camera, *,
                        world_to_camera=None, matrix_source: str | None = None,
                        depth_normals: np.ndarray | None = None,
                        space: str = "auto") -> NormalSpace:
    """Decide the space of ``normals`` (H, W, 3) against planar ``depth_view``.

    Only pixels where depth determines the normal well (:func:`trusted_pixels`, and flat in both
    normal fields) are compared. Camera space is preferred: the given normals are kept as
    camera space when they agree with depth (median below CAMERA_SPACE_MEDIAN_DEG), and also
    when they roughly agree (below CAMERA_SPACE_KEEP_DEG: shading detail such as bump maps)
    and neither ``world_to_camera`` (4x4, ours: column vectors, -Z forward, from the header)
    nor a fitted rotation maps them clearly better (CLEARLY_BETTER_RATIO and _DEG). They are
    declared unusable (rebuilt from depth) only when they agree with depth in no frame.

    ``space``: 'auto' decides as above; 'camera' takes them as camera space without a test;
    'world' rotates them with ``world_to_camera`` when given, else with the fitted rotation.
    ``depth_normals`` may be passed to save the reconstruction.
    """
    if space not in NORMAL_SPACES:
        raise ValueError(f"space must be one of {', '.join(NORMAL_SPACES)}, got {space!r}")
    if space == "camera":
        return NormalSpace("camera", "as given (--normal-space camera)", pixels=0)
    depth_small, cam_small, k = decimate(depth_view, camera)
    if k > 1:
        normals = normals[::k, ::k]
        depth_view, camera, depth_normals = depth_small, cam_small, None
    if depth_normals is None:
        from .normals import reconstruct_normals

        depth_normals = reconstruct_normals(depth_view, camera)
    d_unit, d_ok = _unit(depth_normals)
    g_unit, g_ok = _unit(normals)
    flat = confident_pixels(g_unit, g_ok, d_unit, d_ok)
    trusted, evidence = trusted_pixels(depth_view, camera, d_unit, d_ok)
    mask = flat & trusted
    evidence["not_flat"] = int((trusted & ~flat).sum())
    evidence["trusted"] = int(mask.sum())
    idx = _subsample(mask, FIT_MAX_PIXELS)
    n = int(idx.size)
    rot = None
    if world_to_camera is not None:
        rot = np.asarray(world_to_camera, np.float64)[:3, :3]
        rot = rot / np.linalg.norm(rot, axis=1, keepdims=True)
    if n < MIN_CONFIDENT_PIXELS:
        if space == "world" and rot is not None:
            return NormalSpace("world", f"rotated with {matrix_source or 'the header matrix'} "
                               "(--normal-space world)", rot.tolist(), pixels=n,
                               mirrored=bool(np.linalg.det(rot) < 0), well_determined=False,
                               evidence=evidence)
        return NormalSpace("unknown", f"only {n} pixels where depth determines the normal well; "
                           "used as given (camera space assumed)", pixels=n,
                           well_determined=False, evidence=evidence)
    src = g_unit.reshape(-1, 3)[idx]
    dst = d_unit.reshape(-1, 3)[idx]
    well = _well_determined(src)
    cam_med, cam_inl = _quality(angles_deg(src, dst))
    if space == "auto" and cam_med < CAMERA_SPACE_MEDIAN_DEG and cam_inl >= CAMERA_SPACE_INLIERS:
        return NormalSpace("camera", "agrees with normals derived from depth", None, cam_med,
                           cam_inl, n, well_determined=well, camera_median_deg=cam_med,
                           evidence=evidence)

    def clearly_better(m, i):
        return ((m <= CLEARLY_BETTER_RATIO * cam_med and cam_med - m >= CLEARLY_BETTER_DEG)
                or (i >= cam_inl + CLEARLY_BETTER_INLIERS and m <= cam_med + 1.0))

    if rot is not None:
        best = None
        for cand, note in ((rot, ""), (rot.T, " (transposed)")):
            m, i = _quality(angles_deg(src @ cand.T, dst))
            if best is None or m < best[0]:
                best = (m, i, cand, note)
        if space == "world" or (best[0] < FIT_ACCEPT_MEDIAN_DEG
                                and clearly_better(best[0], best[1])):
            return _world_result(best[2], f"rotated with {matrix_source or 'the header matrix'}"
                                 f"{best[3]}", best[0], best[1], n, well, cam_med, best[0],
                                 evidence)
    fits = []
    for proper in (True, False):
        r, res = fit_rotation(src, dst, proper=proper)
        fits.append((*_quality(res), r, not proper))
    proper_fit, mirror_fit = fits
    chosen = mirror_fit if mirror_fit[0] < REFLECTION_ADVANTAGE * proper_fit[0] else proper_fit
    med, inl, r, mirrored = chosen
    what = "fitted a reflection (left-handed normals)" if mirrored else "fitted a rotation"
    if space == "world" or (med < FIT_ACCEPT_MEDIAN_DEG and inl > 0.5 and clearly_better(med, inl)):
        return _world_result(r, f"{what} from the normals to normals derived from depth", med,
                             inl, n, well, cam_med, med, evidence)
    if cam_med < CAMERA_SPACE_KEEP_DEG:
        return NormalSpace("camera", "roughly agrees with normals derived from depth and no "
                           "rotation maps it better (shading detail, e.g. bump maps)", None,
                           cam_med, cam_inl, n, well_determined=well, camera_median_deg=cam_med,
                           fit_median_deg=med, evidence=evidence)
    return NormalSpace("unknown", "no rotation maps them onto normals derived from depth; "
                       "rebuilt from depth instead (pass --normal-space camera to keep them)",
                       r.tolist(), med, inl, n, mirrored=mirrored, well_determined=well,
                       usable=False, camera_median_deg=cam_med, fit_median_deg=med,
                       evidence=evidence)


def apply_normal_space(normals: np.ndarray, space: NormalSpace) -> np.ndarray:
    """``normals`` mapped into camera space (float32); unchanged if no rotation is needed."""
    if space.rotation is None or not space.usable:
        return normals
    r = np.asarray(space.rotation, np.float64)
    out = np.asarray(normals, np.float64) @ r.T
    return out.astype(np.float32)


def focal_from_positions(position: np.ndarray, depth_view: np.ndarray, camera: Camera):
    """Focal length in pixels from a position pass (any rigid frame: world or camera space).

    Rigid motions keep distances, so for two pixels with planar depths Z1, Z2 and centred pixel
    offsets (a, b): |P1 - P2|^2 = (d(aZ)^2 + d(bZ)^2) / f^2 + dZ^2. Each pair of pixels far
    apart gives 1/f^2; the median is returned with the relative spread, or None when the pass
    does not behave like positions of this depth (spread above FOCAL_SPREAD_LIMIT).
    """
    p = np.asarray(position, np.float64)
    z = np.asarray(depth_view, np.float64)
    h, w = z.shape
    ok = np.isfinite(z) & np.all(np.isfinite(p), axis=-1)
    idx = np.flatnonzero(ok)
    if idx.size < MIN_CONFIDENT_PIXELS:
        return None
    if idx.size > FOCAL_PAIRS:
        idx = idx[np.linspace(0, idx.size - 1, FOCAL_PAIRS).astype(np.int64)]
    # partner: a pixel about a third of the frame away (deterministic shift in the list)
    other = np.roll(idx, idx.size // 3)
    yi, xi = np.divmod(idx, w)
    yo, xo = np.divmod(other, w)
    zi, zo = z.ravel()[idx], z.ravel()[other]
    ai, bi = (xi + 0.5 - camera.cx) * zi, (yi + 0.5 - camera.cy) * zi
    ao, bo = (xo + 0.5 - camera.cx) * zo, (yo + 0.5 - camera.cy) * zo
    dp = p.reshape(-1, 3)[idx] - p.reshape(-1, 3)[other]
    lateral = (ai - ao) ** 2 + (bi - bo) ** 2
    num = np.sum(dp * dp, axis=1) - (zi - zo) ** 2
    good = lateral > 1e-12 * np.maximum(1.0, zi * zi) * (w * w)
    with np.errstate(invalid="ignore", divide="ignore"):
        inv_f2 = num[good] / lateral[good]
    inv_f2 = inv_f2[np.isfinite(inv_f2) & (inv_f2 > 0)]
    if inv_f2.size < MIN_CONFIDENT_PIXELS:
        return None
    f = 1.0 / np.sqrt(inv_f2)
    med = float(np.median(f))
    q1, q3 = np.quantile(f, [0.25, 0.75])
    spread = float((q3 - q1) / med)
    if spread > FOCAL_SPREAD_LIMIT:
        return None
    return med, spread


# ----------------------------------------------------------------------------- depth kind

def _ray_length(shape, camera: Camera) -> np.ndarray:
    h, w = shape
    i = (np.arange(w, dtype=np.float64) + 0.5 - camera.cx) / camera.f_px
    j = (np.arange(h, dtype=np.float64) + 0.5 - camera.cy) / camera.f_px
    return np.sqrt(1.0 + i[None, :] ** 2 + j[:, None] ** 2)


def _triple_masks(valid: np.ndarray, s: int, d: np.ndarray) -> list:
    """Per axis (0, 1): the triples over step s that lie on one smooth surface (all three
    valid, both raw-depth steps within a factor DEPTH_KIND_SMOOTH_RATIO of each other: a
    triple across a silhouette votes at random otherwise); None where the axis is too short.
    The masks depend on the raw depth only, so every reading shares them."""
    masks = []
    for axis in (0, 1):
        v = np.moveaxis(valid, axis, 0)
        r = np.moveaxis(d, axis, 0)
        if v.shape[0] <= 2 * s:
            masks.append(None)
            continue
        ok = v[:-2 * s] & v[s:-s] & v[2 * s:]
        with np.errstate(invalid="ignore"):
            s1 = np.abs(r[s:-s] - r[:-2 * s])
            s2 = np.abs(r[2 * s:] - r[s:-s])
            ok &= (s1 <= DEPTH_KIND_SMOOTH_RATIO * s2) & (s2 <= DEPTH_KIND_SMOOTH_RATIO * s1)
        masks.append(ok)
    return masks


def _second_differences(q: np.ndarray, valid: np.ndarray, s: int, d: np.ndarray,
                        masks: list | None = None) -> np.ndarray:
    """Relative second differences of q over step s along x and y, flat, over the triples of
    :func:`_triple_masks` (pass ``masks`` to reuse them across readings)."""
    if masks is None:
        masks = _triple_masks(valid, s, d)
    vals = []
    for axis in (0, 1):
        ok = masks[axis]
        if ok is None:
            continue
        a = np.moveaxis(q, axis, 0)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.abs(a[:-2 * s] - 2.0 * a[s:-s] + a[2 * s:]) / np.abs(a[s:-s])
        vals.append(rel[ok])
    return np.concatenate(vals) if vals else np.zeros(0)


def _votes(residuals: np.ndarray):
    """Per triple, the reading with the clearly smallest residual (DEPTH_KIND_MARGIN below the
    runner-up); returns (votes per reading, number of decisive triples)."""
    if residuals.shape[0] == 3:
        # smallest and second smallest of three rows without a sort (same values as
        # np.sort(axis=0)[:2]; the residuals are finite: q is finite on valid triples)
        r0, r1, r2 = residuals
        lo01 = np.minimum(r0, r1)
        first = np.minimum(lo01, r2)
        second = np.maximum(lo01, np.minimum(np.maximum(r0, r1), r2))
    else:
        order = np.sort(residuals, axis=0)
        first, second = order[0], order[1]
    decisive = (np.isfinite(second) & (second > DEPTH_KIND_MARGIN * first)
                & (second > DEPTH_KIND_NOISE_FLOOR))
    winner = np.argmin(residuals[:, decisive], axis=0)
    return np.bincount(winner, minlength=residuals.shape[0]), int(decisive.sum())


def detect_depth_kind(depth_raw: np.ndarray, camera: Camera, *,
                      position: np.ndarray | None = None) -> DepthKind:
    """Planar, radial or inverse (1/Z) depth, from a camera-space position pass when there is
    one, else from locally planar regions. ``detected`` is False when it is a guess."""
    depth_raw, camera, k = decimate(np.asarray(depth_raw), camera)
    if position is not None and k > 1:
        position = position[::k, ::k]
    d = np.asarray(depth_raw, np.float64)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(d) & (d > 0) & (d < SKY_DEPTH)
    if position is not None:
        p = np.asarray(position, np.float64)
        ok = valid & np.all(np.isfinite(p), axis=-1) & (np.sum(p * p, axis=-1) > 0)
        if ok.sum() >= MIN_CONFIDENT_PIXELS:
            dv, pv = d[ok], p[ok]
            with np.errstate(invalid="ignore", divide="ignore"):
                errs = {"planar": np.median(np.abs(-pv[:, 2] - dv) / dv),
                        "radial": np.median(np.abs(np.linalg.norm(pv, axis=1) - dv) / dv),
                        "inverse": np.median(np.abs(1.0 + pv[:, 2] * dv))}
            kind = min(errs, key=errs.get)
            if errs[kind] < POSITION_MATCH_REL:
                return DepthKind(kind, True, "matches the camera-space position pass",
                                 {k: float(v) for k, v in errs.items()})
    ray = _ray_length(d.shape, camera)
    with np.errstate(invalid="ignore", divide="ignore"):
        qs = {"planar": 1.0 / d, "radial": ray / d, "inverse": d}
    kinds = list(qs)
    best_step = None
    for step in DEPTH_KIND_STEPS:
        masks = _triple_masks(valid, step, d)
        res = np.stack([_second_differences(qs[k], valid, step, d, masks) for k in kinds])
        if res.shape[1] == 0:
            continue
        votes, n = _votes(res)
        if n == 0:
            continue
        share = votes / n
        order = np.argsort(-share)
        sep = share[order[0]] / max(share[order[1]], 1e-9)
        if best_step is None or (n >= MIN_CONFIDENT_PIXELS and sep > best_step[0]):
            best_step = (sep, share, order, n, step)
    if best_step is None:
        return DepthKind("planar", False, "too little tilted geometry to tell; assumed planar", {})
    sep, share, order, n, step = best_step
    scores = {k: float(share[i]) for i, k in enumerate(kinds)}
    best, second = kinds[order[0]], kinds[order[1]]
    if n >= MIN_CONFIDENT_PIXELS and share[order[0]] >= DEPTH_KIND_MIN_SHARE and sep >= DEPTH_KIND_MARGIN:
        return DepthKind(best, True, f"1/Z is affine on flat surfaces for this reading ({share[order[0]]:.0%} "
                         f"of {n} decisive pixel triples, {second} {share[order[1]]:.0%}; step {step} px)",
                         scores)
    return DepthKind("planar", False, f"flat surfaces do not separate the readings ({best} "
                     f"{share[order[0]]:.0%}, {second} {share[order[1]]:.0%} of {n} decisive "
                     "triples); assumed planar", scores)
