"""Typed settings of a calibration run, with their defaults in one place: the extrinsic
solver's (:class:`SolverSettings`) and the whole run's (:class:`CalibrationSettings`, dumped
into ``extrinsics.yaml``), the next-pose planner's (:class:`PlanSettings`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class SolverSettings:
    """Weights, loss and rejection thresholds of the extrinsic solve (defaults in one place).

    Attributes:
        point_sigma_m, edge_sigma_m, corner_sigma_m, pixel_sigma_px: initial residual sigmas
            and (x ``sigma_floor_fraction``) the floors of the re-estimated ones.
        use_edges, use_corners, use_pixels: include those terms (plane is always in).
        loss, f_scale: ``scipy.optimize.least_squares`` robust loss and its scale in sigmas.
        max_points_per_capture: LiDAR board points per capture used in the plane term
            (evenly subsampled beyond it, for speed).
        reestimate_sigmas: solve twice, re-estimating the sigmas from the first residuals.
        capture_sigma_terms, capture_sigma_prior_rows: the joint refinement's terms
            (``image``, ``plane``, ``edge``, ``corner``) whose rows are weighted per capture by
            that capture's own scatter (its PnP RMS, then its residuals' MAD), shrunk towards
            the term's pooled sigma as if that were ``capture_sigma_prior_rows`` more rows
            (:func:`.residuals.capture_sigmas`). Default ``("image",)``: a far or poorly
            imaged board's corners count by their own scatter (on the simulated plan bench
            a start capture whose corners scattered 5x the others' held one seed at 0.21 deg;
            on the real ACFR captures 2.63 px against 2.61 with one pooled sigma); all four
            terms lower the error RMS 10-20 % on simulated captures but raise the ACFR
            reprojection error 3-5 %. The predicted sigma models the image term's weights
            (:func:`.predicted.image_sigma_ratios`).
        edge_offset: in the joint refinement, estimate a common outward offset of the ring
            end points from the board edges (a beam footprint: the median signed edge
            residual of the first solve) and measure the edge term from the board grown by it.
        reject_outliers, reject_k_mad: reject captures whose error exceeds
            median + k * 1.4826 * MAD of the others (and the absolute floors below).
        reject_floor_*: errors below these never reject a capture.
        max_reject_fraction: at most this fraction of the captures is rejected.
        min_captures: fewer usable captures raise CalibrationError.
        diversity_min: warn when the boards' normals spread less than this (smallest singular
            value of the stacked unit normals / sqrt(n); ~ sine of the typical tilt).
        joint: after rejection, refine the extrinsic together with every board pose from the
            image corners and the LiDAR terms (:func:`.joint.refine_joint`; ~1.5 s more for 40
            captures; better where PnP's depth/tilt is the limit, e.g. boards far away).
    """

    point_sigma_m: float = 0.02
    edge_sigma_m: float = 0.03
    corner_sigma_m: float = 0.05
    pixel_sigma_px: float = 20.0
    sigma_floor_fraction: float = 0.1
    use_edges: bool = True
    use_corners: bool = True
    use_pixels: bool = False
    loss: str = "huber"
    f_scale: float = 2.5
    max_points_per_capture: int = 500
    reestimate_sigmas: bool = True
    capture_sigma_terms: tuple[str, ...] = ("image",)
    capture_sigma_prior_rows: float = 10.0
    edge_offset: bool = True
    reject_outliers: bool = True
    reject_k_mad: float = 4.0
    reject_floor_translation_m: float = 0.05
    reject_floor_rotation_deg: float = 2.0
    reject_floor_reprojection_px: float = 10.0
    reject_floor_plane_rms_m: float = 0.03
    max_reject_fraction: float = 0.4
    min_captures: int = 3
    diversity_min: float = 0.1
    joint: bool = True

    def __post_init__(self):
        for name in ("point_sigma_m", "edge_sigma_m", "corner_sigma_m", "pixel_sigma_px"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"solver: {name} must be positive")
        object.__setattr__(self, "capture_sigma_terms", tuple(self.capture_sigma_terms))
        bad = set(self.capture_sigma_terms) - {"image", "plane", "edge", "corner"}
        if bad:
            raise ConfigError(
                f"solver: capture_sigma_terms must be among image, plane, edge, corner, "
                f"got {sorted(bad)}"
            )
        if self.capture_sigma_prior_rows < 0:
            raise ConfigError("solver: capture_sigma_prior_rows must be >= 0")
        if self.loss not in ("linear", "huber", "soft_l1", "cauchy", "arctan"):
            raise ConfigError(f"solver: unknown loss {self.loss!r}")
        if self.min_captures < 3:
            raise ConfigError("solver: min_captures must be >= 3 (3 non-parallel boards)")


@dataclass(frozen=True)
class PredictionSettings:
    """The noise model of the predicted accuracy (:mod:`.predicted`; defaults in one place).

    Attributes:
        solver: the solver settings the fit used (its sigma floors, terms).
        capture_tilt_floor_deg, capture_shift_floor_m: floors of the per-capture random
            offset's std (rotation about each board axis; shift along each), for when few
            captures cannot show their scatter.
        range_offset_std_m, scale_floor, view_offset_floor_m: std of the common terms on top
            of their estimate: a LiDAR range offset (m), a depth scale of the camera's boards
            against the LiDAR's (relative), an offset along the board normal of (1 - cos(view
            angle)) x this (m): errors no capture count averages away.
    """

    solver: SolverSettings = field(default_factory=SolverSettings)
    capture_tilt_floor_deg: float = 0.02
    capture_shift_floor_m: float = 0.0005
    range_offset_std_m: float = 0.0005
    scale_floor: float = 0.0002
    view_offset_floor_m: float = 0.0005

    def __post_init__(self):
        for name in (
            "capture_tilt_floor_deg",
            "capture_shift_floor_m",
            "range_offset_std_m",
            "scale_floor",
            "view_offset_floor_m",
        ):
            if getattr(self, name) < 0:
                raise ConfigError(f"prediction: {name} must be >= 0")


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of one calibration run (dumped into ``extrinsics.yaml``).

    Attributes:
        solver: extrinsic solver settings.
        image, lidar: settings objects of the image / LiDAR board detectors (None = theirs).
        leave_one_out: compute the errors of each used capture under a fit without it.
        figures: write the error bar charts and the coverage plot.
        overlays: write one overlay image per capture with features (``overlays/``).
        overlay_scale: overlay image size relative to the input image.
        export_kitti, export_ros: also write ``calib_velo_to_cam.txt`` /
            ``static_transform_publisher.txt``.
        ros_parent_frame, ros_child_frame: frame ids of the ROS export: the LiDAR's (parent)
            and the camera's optical frame (child; x right, y down, z forward).
        guide_lidar, guide_after, guide_margin_m: once ``guide_after`` captures have
            features, estimate the extrinsic (again at 2x, 4x ... as many) and look for the
            board in the next clouds first inside a box of half-size board half-diagonal +
            ``guide_margin_m`` around where the image puts it (whole sweep as fallback).
        board_size_tolerance_m: warn when the LiDAR's median board size differs from
            ``board.yaml`` by more than this (either side).
        ring_corrections: ``"auto"`` (default), ``"on"`` or ``"off"``: estimate one range
            correction per LiDAR ring with the extrinsic (:mod:`.ring_corrections`);
            ``auto``: when the clouds have a ``ring`` field, at least ``ring_min_captures``
            captures have features and the held-out test says they help
            (:func:`.ring_corrections.ring_gate`).
        ring_gate_folds, ring_gate_min_gain, ring_gate_min_t: that test: cross-validation
            folds over the captures, and how much the corrections must lower the held-out
            captures' mean squared point-to-plane distance (relative) and how consistently
            (paired t statistic over the captures) to be estimated.
        ring_iterations: estimate / correct / re-detect passes; ring_prior_m: the Gaussian
            prior (sigma, m) that keeps rings seen by few boards near 0; ring_mean_sigma_m:
            a prior (sigma, m) on the mean correction (None: the data decide).
        jobs: worker processes for the image side (0: the CPU count, at most 4).
        prediction: the noise model of the predicted accuracy (its ``solver`` is replaced by
            ``solver`` above when used).
        target_translation_m, target_rotation_deg: per-axis 1-sigma targets of the verdict
            (m; deg).
        initial_T_cam_lidar: optional (4, 4) starting extrinsic (e.g. a recording's
            ``/tf_static``), used in place of the data-driven first guess of the solve
            (None: the guess from the boards); stored as a tuple of 4 rows.
    """

    solver: SolverSettings = field(default_factory=SolverSettings)
    image: object | None = None
    lidar: object | None = None
    leave_one_out: bool = True
    figures: bool = True
    overlays: bool = True
    overlay_scale: float = 0.5
    export_kitti: bool = False
    export_ros: bool = False
    ros_parent_frame: str = "lidar"
    ros_child_frame: str = "camera"
    board_size_tolerance_m: float = 0.06
    guide_lidar: bool = True
    guide_after: int = 4
    guide_margin_m: float = 0.4
    ring_corrections: str = "auto"
    ring_min_captures: int = 6
    ring_gate_folds: int = 3
    ring_gate_min_gain: float = 0.02
    ring_gate_min_t: float = 2.0
    ring_iterations: int = 2
    ring_prior_m: float = 0.03
    ring_mean_sigma_m: float | None = None
    jobs: int = 0
    prediction: PredictionSettings = field(default_factory=PredictionSettings)
    target_translation_m: float = 0.01
    target_rotation_deg: float = 0.2
    initial_T_cam_lidar: tuple | None = None

    def __post_init__(self):
        if self.ring_corrections not in ("auto", "on", "off"):
            raise ConfigError(
                f"ring_corrections must be auto, on or off, got {self.ring_corrections!r}"
            )
        if self.ring_gate_folds < 2:
            raise ConfigError(f"ring_gate_folds must be >= 2, got {self.ring_gate_folds}")
        if not (self.target_translation_m > 0 and self.target_rotation_deg > 0):
            raise ConfigError(
                "target_translation_m and target_rotation_deg must be > 0, got "
                f"{self.target_translation_m}, {self.target_rotation_deg}"
            )
        if self.initial_T_cam_lidar is not None:
            T = _checked_transform(self.initial_T_cam_lidar, "initial_T_cam_lidar")
            object.__setattr__(self, "initial_T_cam_lidar", tuple(map(tuple, T.tolist())))

    def to_dict(self) -> dict:
        skip = ("solver", "image", "lidar", "prediction")
        out = {k: v for k, v in self.__dict__.items() if k not in skip}
        out["solver"] = asdict(self.solver)
        out["prediction"] = {k: v for k, v in asdict(self.prediction).items() if k != "solver"}
        if self.initial_T_cam_lidar is not None:
            out["initial_T_cam_lidar"] = [list(r) for r in self.initial_T_cam_lidar]
        for k in ("image", "lidar"):
            v = getattr(self, k)
            out[k] = asdict(v) if v is not None and hasattr(v, "__dataclass_fields__") else v
        return out


def _checked_transform(value, name: str):
    """(4, 4) float array of a rigid transform, or ConfigError naming the setting."""
    import numpy as np

    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a 4x4 matrix of numbers ({exc})") from exc
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ConfigError(f"{name}: expected a finite 4x4 matrix, got shape {T.shape}")
    from lidarcam.errors import DataError
    from lidarcam.geometry import check_rotation

    if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-9):
        raise ConfigError(f"{name}: not a rigid transform (last row {T[3].tolist()}, not 0 0 0 1)")
    try:
        check_rotation(T[:3, :3], "its 3x3 block", tol=1e-4)
    except DataError as exc:
        raise ConfigError(f"{name}: not a rigid transform ({exc})") from exc
    return T


@dataclass(frozen=True)
class PlanSettings:
    """Limits of the poses a user can hold and the targets of the plan (defaults here).

    (:mod:`.plan`; here so that the command line reads its defaults without importing the
    planner.)

    Attributes:
        n_poses: poses to propose (K).
        range_m: (min, max) distance of the board centre from the camera (metres).
        max_tilt_deg: largest angle between the board normal and the line of sight.
        image_margin_px: the whole board must project this far inside the image borders.
        min_rings, min_ring_points: scan rings that must cross the board, each with at
            least this many returns on it.
        fov_margin_deg: the board must lie this far inside the rings' vertical span.
        ground_clearance_m: the board's lowest point this far above the ground, when the
            clouds show one (:attr:`.plan_features.ScanPattern.ground_lidar`).
        target_translation_m, target_rotation_deg: 1-sigma targets per axis; the worst
            axis relative to its target is what each step reduces.
        max_candidates: candidates kept for the greedy search (evenly thinned, seeded).
        seed: seed of the candidates' order (the plan is deterministic for given inputs).
        tie_tolerance: candidates whose worst axis is within this fraction of the best are
            compared on their next worst axis (and so on).
        min_separation_deg, min_separation_m: two proposed poses differ by at least this
            angle between their normals or this distance between their centres (a pose
            proposed twice tells the user nothing new to do).
        reliable_rings, reliable_ring_points, weight_power: a candidate's information is
            discounted when fewer rings (or returns per ring) cross it
            (:func:`.plan_features.detection_weight`; weight_power 0: no discount).
        rank_common_estimate: rank the candidates with the common terms (range offset,
            depth scale, view offset) as the captures estimate them; default False: at
            their floors (from few captures that estimate is mostly noise, and chasing it
            drew the plan to far, sparsely hit boards). The reported std use the estimate.
    """

    n_poses: int = 3
    range_m: tuple[float, float] = (1.5, 6.0)
    max_tilt_deg: float = 45.0
    image_margin_px: float = 20.0
    min_rings: int = 4
    min_ring_points: int = 3
    fov_margin_deg: float = 0.3
    ground_clearance_m: float = 0.2
    target_translation_m: float = CalibrationSettings.target_translation_m  # the verdict's
    target_rotation_deg: float = CalibrationSettings.target_rotation_deg
    max_candidates: int = 300
    tie_tolerance: float = 0.05
    min_separation_deg: float = 10.0
    min_separation_m: float = 0.3
    reliable_rings: int = 8
    reliable_ring_points: int = 10
    weight_power: float = 2.0
    rank_common_estimate: bool = False
    seed: int = 0

    def __post_init__(self):
        lo, hi = self.range_m
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.3 <= lo < hi <= 100.0):
            raise ConfigError(f"plan: range_m must be (min, max), 0.3 <= min < max, got {lo, hi}")
        if not 0 <= self.max_tilt_deg <= 80:
            raise ConfigError(f"plan: max_tilt_deg must be in [0, 80], got {self.max_tilt_deg}")
        if self.n_poses < 1 or self.n_poses > 50:
            raise ConfigError(f"plan: n_poses must be in [1, 50], got {self.n_poses}")
        if self.min_rings < 1 or self.min_ring_points < 2:
            raise ConfigError("plan: min_rings must be >= 1 and min_ring_points >= 2")
        if self.target_translation_m <= 0 or self.target_rotation_deg <= 0:
            raise ConfigError("plan: target_translation_m and target_rotation_deg must be > 0")
        if self.max_candidates < 1 or self.image_margin_px < 0:
            raise ConfigError("plan: max_candidates must be >= 1 and image_margin_px >= 0")
        if min(self.reliable_rings, self.reliable_ring_points) < 1 or self.weight_power < 0:
            raise ConfigError("plan: reliable_rings/_ring_points must be >= 1, weight_power >= 0")
