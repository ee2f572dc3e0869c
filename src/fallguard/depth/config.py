"""Parameters of the depth path, with defaults for a Kinect/Astra-class camera at 0.5-4 m.

``sensor`` names a depth camera family (:mod:`fallguard.depth.sensors`): its preset
replaces the noise prior, the working range and the disparity step below (``"auto"``,
the default, guesses the family from the image size; ``"custom"`` keeps these fields).

Every number of the depth path lives here, each with its unit and physical meaning.
The same defaults serve table-top scenes (mOSD), floor scenes (pcl_floor) and the
simulated home scenes. A TOML file can override any field::

    [depth]
    floor_margin_k_sigma = 3.0
    min_object_height_m = 0.025

Depth noise model
-----------------
Structured-light and stereo depth noise grows with the square of the distance
(constant noise in disparity): ``sigma_z(z) = noise_sigma0_m + noise_sigma2_per_m * z**2``.
The defaults give 2.2 mm at 1 m and 1.3 cm at 3 m, the size of published Kinect v1
figures; on the mOSD table (real Kinect) the plane residuals measured 1.5-2.4 mm at
0.73-0.88 m where the model says 1.5-1.9 mm. Every threshold that compares depths
scales with this sigma, so the same parameters hold near and far.

The model is only the prior: every frame measures the noise on its own floor
(:mod:`fallguard.depth.noise`), and the floor margin, the region-growing jump and crease
tests and the minimum object height use the measured noise.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import overload

import numpy as np

from fallguard.config_file import dataclass_from_table, read_toml
from fallguard.errors import InputError


@dataclass(frozen=True)
class DepthConfig:
    """Configuration of floor fitting and obstacle segmentation.

    Sensor and noise prior
    ~~~~~~~~~~~~~~~~~~~~~~
    sensor : str
        "auto", "custom" or a preset of :data:`fallguard.depth.sensors.SENSORS`; a preset
        sets the four fields below and ``disparity_step_per_m``.
    noise_sigma0_m, noise_sigma2_per_m : float
        Prior depth noise ``sigma_z(z) = sigma0 + sigma2 * z**2`` (metres, z in metres).
    min_depth_m, max_depth_m : float
        Depth outside this range is treated as invalid (sensor working range).
    disparity_step_per_m : float
        Depth resolution of a triangulating sensor: depth comes in steps of
        ``disparity_step_per_m * z**2`` (0 for continuous depth).

    Measured noise
    ~~~~~~~~~~~~~~
    measure_noise : bool
        Measure ``sigma_z`` on every frame's floor (else the prior is used as it is); the
        prior stays its lower bound.
    noise_window_px : int
        Side (grid pixels) of the local floor mean that the residuals are taken from: a
        high-pass, so a slow floor bias (ramps, camber, a slightly wrong plane) is not
        counted as noise.
    noise_bin_m : float
        The residual spread is measured in depth bins this wide.
    noise_min_bin_samples : int
        Fewer floor samples in a bin and it is not measured.
    noise_max_bin_samples : int
        At most about this many floor cells per bin are sampled (evenly): the robust
        spread of 2000 samples is within a few percent, and sampling all costs as much as
        the segmentation.
    noise_prior_samples : float
        Weight of the prior in every bin, in samples: with less floor than this the
        estimate stays near the prior.
    noise_smoothing_frames : float
        In sequences, bins are averaged over about this many frames (exponential decay).
    noise_max_gap_s : float
        A frame this much later than the previous one (or earlier) starts a new sequence.

    Floor (support plane)
    ~~~~~~~~~~~~~~~~~~~~~
    ransac_sample_stride_px : int
        RANSAC scores planes on every n-th pixel in both directions (16: 1200 samples of a
        640x480 frame, ten for every 1% of it; the refinement then uses far more points).
    ransac_hypotheses : int
        Plane hypotheses per frame, all scored in one batched operation.
    ransac_seed : int
        Seed of the hypothesis sampler (results are reproducible).
    floor_inlier_k_sigma : float
        A point is a plane inlier when its distance is below ``k * sigma_z(z)``
        (plus ``floor_inlier_min_m``) while fitting.
    floor_inlier_min_m : float
        Added to the inlier threshold: the floor is not perfectly flat (tiles, carpet).
    floor_refine_iterations : int
        Least-squares refinements on the inliers after RANSAC.
    floor_min_inlier_ratio : float
        A plane with fewer inliers (over valid pixels) is not accepted as floor.
    floor_min_area_m2 : float
        Nor one covering less floor area than this (a box top is not a floor).
    max_floor_tilt_deg : float
        Without a pose: the floor normal must be within this angle of the camera's
        up direction (-y in the optical frame); walls (90 deg) and ceilings are refused.
    min_camera_height_m, max_camera_height_m : float
        Without a pose: the plane's distance from the camera must be in this range.
    pose_normal_tolerance_deg, pose_height_tolerance_m : float
        With ``T_world_camera``: the floor normal must be within this angle of world up
        and the camera height within this distance of the pose's height above the floor.
    floor_z_world_m : float
        Height of the floor in the world frame (0 for ROS ``map``/``odom``; set it for a
        world such as a motion-capture frame whose origin is not on the floor).

    Which support plane is the floor
    ~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~
    floor_parallel_tolerance_deg : float
        Without a pose, a plane within this angle of the largest one and at least
        ``floor_min_step_m`` below it is a lower level of the same scene (the floor under a
        table); the lowest such plane that passes the floor's size tests is the floor.
    floor_min_step_m : float
        Smallest height difference between two such levels (a low coffee table is 0.3-0.4 m
        high; the far floor's bias and a rug are centimetres).
    prior_height_tolerance_m : float
        With a camera-height prior (``fit_floor_organized``'s ``camera_height_prior_m``,
        the pipeline's ``localization.fallback_camera_height_m``): a support plane whose
        distance from the camera differs from the prior by more is not the floor (a table).
        Wider than the pose's tolerance: the prior is a user's estimate, not tracked.

    Depth-scale check
    ~~~~~~~~~~~~~~~~~
    scale_check_stride_px : int
        The check reads every n-th pixel in both directions (a median needs few samples).
    scale_check_min_samples : int
        Fewer valid samples than this are too few to judge the scale by.

    Floor removal
    ~~~~~~~~~~~~~
    floor_margin_k_sigma : float
        Points below ``k * sigma_h`` above the plane are floor; ``sigma_h`` is the depth
        noise at that distance seen along the floor normal.
    floor_margin_min_m, floor_margin_max_m : float
        Bounds of that margin: never below the floor's own roughness; the upper bound only
        keeps a wrong noise estimate from removing everything (what can be seen at a
        distance is ``min_detectable_height``, see ``detect_k_sigma``).
    max_object_height_m : float
        Points higher than this above the floor are not obstacles (table tops, shelves
        seen from below are handled by the hazard stage; this only bounds the search).

    Depth cleaning
    ~~~~~~~~~~~~~~
    speckle_max_frac : float
        An island of valid depth (surrounded by invalid depth) smaller than this fraction
        of the grid is a speckle, never a candidate (0.2 % is 615 pixels of a 640x480
        frame: the size of a 5 cm thing at 1.5 m, which stands on a floor with depth).
    hole_min_area_frac : float
        An invalid region covering at least this fraction of the grid is a large hole
        (the no-depth band of a stereo camera, the registration border, a window).
    hole_band_m : float
        Depth next to a large hole, up to this far from it on the surface, is checked for
        the smoothed ramp that stereo matching leaves there; 0 turns the test off. Set by
        the sensor preset: on for active stereo only (a structured-light or ToF camera has
        no such ramp beside its shadows, and the face of a real object in front of its
        shadow rises towards it; see ``border_ramp_frac`` for the registration band).
    border_ramp_frac : float
        Without ``hole_band_m``: the same test beside the no-depth bands along the left
        and right image border only (where registered depth does not cover the colour
        image), within this share of the image width of the band, on candidate patches
        that lie within it as a whole (a thing cut by the band reaches out of it). The
        bend comes from the registration's interpolation and the correlation window, so
        its width is in pixels: a Kinect's depth bends up by 3-6 cm within 20 px (3 % of
        640) of its band. Set by the sensor preset (structured light); 0 turns it off.
    border_band_frac, border_band_invalid_frac : float
        Those bands: the runs of columns from the left or right border, at most this
        share of the image width (a Kinect's registration band is 1-6 % of it), in which
        at least this share of the cells has no depth (the band runs the whole height;
        a thing's shadow that reaches the border does not).
    hole_ramp_k_sigma : float
        A candidate patch next to a hole is that artefact when its height falls with the
        distance from the hole by more than this many noise sigmas: the real surface
        does not rise towards the place where depth stops.
    hole_ramp_max_rise_k_sigma : float
        The ramp is followed from the hole over cells that stand at most this many noise
        sigmas above the lowest cell on the way: it falls away from the hole, so the
        search does not climb an object's smoothed edge onto its top. 3 and 4 gave the
        same D415 figures in 10 image modes (README).

    Region growing
    ~~~~~~~~~~~~~~
    grid_stride_px : int or None
        Segmentation runs on a grid downsampled by this factor (masks are upsampled);
        None: the stride that makes the grid about ``grid_width_px`` wide, so the cost
        per frame grows no faster than the pixel count.
    grid_width_px : int
        Target grid width for the automatic stride.
    smooth_window_px : int
        Box window (on the grid) used to smooth inverse depth before curvature tests.
    jump_k_sigma : float
        Neighbours are disconnected when their depth differs by more than the step a
        surface at ``max_incidence_deg`` would make, plus ``k * sigma_z``.
    max_incidence_deg : float
        Steepest surface (angle between ray and normal) still grown across.
    crease_step_px : int
        Half-length (grid pixels) of the stencil measuring the change of slope across a link.
    concave_crease_deg : float
        A link is cut where the surface bends concavely (a valley seen from the camera,
        where two objects or an object and its support meet) by more than this angle.
        Convex bends (the edges of one box) are kept: objects are grown across them.
    crease_k_sigma : float
        The bend must also exceed this many noise sigmas of the curvature measure.
    min_object_points : int
        Minimum object size in full-resolution pixels.
    partial_seed_points : int
        A region may also grow from a smaller seed (full-resolution pixels of edge-free
        core) that no larger region took, when a nearer surface hides its bottom
        (``occlusion_search_px``): a thing behind a desk edge or a chair shows a strip
        whose depth edges leave a core of 40-50 pixels (the TUM frame's bin under the
        desk, 9 rows high). It must still reach ``min_object_points`` with its edges;
        elsewhere (on open floor) a small core is floor noise and grows nothing.
    occlusion_search_px : int
        An object's bottom is hidden in a column when within this many rows below its
        lowest pixel the depth is nearer by more than a depth jump (the rows between are
        its edge's mixed pixels: the edge band is two grid cells wide at stride 2).
    occluded_bottom_min_fraction : float
        ... and hidden when that holds for at least this share of its columns.
    min_object_size_m : float
        Minimum largest extent of an object.
    min_object_height_m : float
        Minimum height above the floor of an object's upper quarter (75th percentile of
        its points, which noise barely moves); thinner things are floor texture,
        reflections, or too thin for depth (a 2 cm book).
    detect_k_sigma : float
        The minimum detectable height at depth z is the larger of ``min_object_height_m``
        and ``detect_k_sigma * sigma_h(z)`` plus one depth step seen along the floor
        normal, with the measured noise: floor ripples at any range stay below it.
    max_object_size_m : float
        Maximum largest extent (bigger segments are furniture or walls).
    peel_oversized : bool
        A segment larger than ``max_object_size_m`` loses its points below the minimum
        detectable height and is grown again: what stands in a floor-noise patch stays.

    The floor around an object (:mod:`fallguard.depth.local_floor`)
    ~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~~
    local_floor_ring_m : float
        An object must also rise ``detect_k_sigma`` noise sigmas above the floor within
        this distance of it (at its depth), with that floor's own level and spread: 10 cm
        is the floor it stands on (hundreds of grid cells at 1-4 m), near enough that a
        slope or a noisier patch of the floor is the same under and around it.
    local_floor_gap_px : int
        Grid cells next to the object left out of that ring: its rim's mixed pixels (one
        block straddling the edge, one dilated edge cell).
    local_floor_max_rise : float
        Cells of the ring up to this many times the minimum detectable height at their
        depth count as floor: floor-noise bumps pass that height by less (the noisy
        patches of stereo ground by less than a third), the things beside an object in clutter
        stand higher (on the mOSD table the ring's level reached 18 cm without this).
    local_floor_min_cells : int
        With fewer floor cells around it the object is not tested (too few for a median
        and a spread; an object amid others).
    floor_step_band_px : int
        The step at an object's border (:func:`fallguard.depth.local_floor.continues_floor`)
        is measured between its cells and the floor cells within this many grid cells of
        it, beyond the rim's ``local_floor_gap_px``, each side averaged over a square this
        wide: 4 cells (8 pixels at stride 2) hold 16 samples per side, a quarter of a
        sigma of noise, and still lie within a few centimetres of the border at 1-4 m.
    floor_step_quantile, floor_step_k_sigma : float
        A low object whose border step stays below ``floor_step_k_sigma`` height-noise
        sigmas along this share of the floor beside it is a patch of floor. A patch's step
        is 1-3 sigmas (the margin splits one surface into cells above and below it: the
        TUM frame's floor under the desk, 3.1 sigmas at its 90th percentile); a thing's
        is its height behind its top edge or along its sides, which every thing seen has
        on more than a tenth of its border (on the shared real frames, the mOSD tables
        and the simulated scenes 6.3-37 sigmas: a 2.7 cm flat thing of a simulated scene
        6.3, the D415 rock 11).

    Object measurement
    ~~~~~~~~~~~~~~~~~~
    object_sample_points : int
        An object's height percentiles, centroid, footprint and mean colour are measured
        on every k-th of its pixels in raster order (evenly spread), with k = its pixel
        count // this (so this to twice this many points); its mask and point count keep
        all of them. At 1000 the 2nd and 98th percentiles rest on 20+ points each and
        heights and centroid move by about a millimetre against using every pixel.
    """

    sensor: str = "auto"
    noise_sigma0_m: float = 0.0008
    noise_sigma2_per_m: float = 0.0014
    min_depth_m: float = 0.3
    max_depth_m: float = 5.0
    disparity_step_per_m: float = 0.0029

    measure_noise: bool = True
    noise_window_px: int = 15
    noise_bin_m: float = 0.5
    noise_min_bin_samples: int = 50
    noise_max_bin_samples: int = 2000
    noise_prior_samples: float = 200.0
    noise_smoothing_frames: float = 10.0
    noise_max_gap_s: float = 1.0

    ransac_sample_stride_px: int = 16
    ransac_hypotheses: int = 128
    ransac_seed: int = 0
    floor_inlier_k_sigma: float = 3.0
    floor_inlier_min_m: float = 0.004
    floor_refine_iterations: int = 2
    floor_min_inlier_ratio: float = 0.08
    floor_min_area_m2: float = 0.1
    max_floor_tilt_deg: float = 75.0
    min_camera_height_m: float = 0.15
    max_camera_height_m: float = 3.0
    pose_normal_tolerance_deg: float = 15.0
    pose_height_tolerance_m: float = 0.15
    floor_z_world_m: float = 0.0

    floor_parallel_tolerance_deg: float = 10.0
    floor_min_step_m: float = 0.2
    prior_height_tolerance_m: float = 0.3

    scale_check_stride_px: int = 8
    scale_check_min_samples: int = 100

    floor_margin_k_sigma: float = 3.0
    floor_margin_min_m: float = 0.006
    floor_margin_max_m: float = 0.05
    max_object_height_m: float = 2.0

    speckle_max_frac: float = 0.002
    hole_min_area_frac: float = 0.01
    hole_band_m: float = 0.0
    border_ramp_frac: float = 0.0
    border_band_frac: float = 0.1
    border_band_invalid_frac: float = 0.95
    hole_ramp_k_sigma: float = 3.0
    hole_ramp_max_rise_k_sigma: float = 4.0

    grid_stride_px: int | None = None
    grid_width_px: int = 320
    smooth_window_px: int = 3
    jump_k_sigma: float = 4.0
    max_incidence_deg: float = 78.0
    crease_step_px: int = 2
    concave_crease_deg: float = 12.0
    crease_k_sigma: float = 4.0
    min_object_points: int = 150
    partial_seed_points: int = 40
    occlusion_search_px: int = 6
    occluded_bottom_min_fraction: float = 0.5
    min_object_size_m: float = 0.03
    min_object_height_m: float = 0.025
    detect_k_sigma: float = 3.0
    max_object_size_m: float = 2.0
    peel_oversized: bool = True

    local_floor_ring_m: float = 0.1
    local_floor_gap_px: int = 2
    local_floor_max_rise: float = 2.0
    local_floor_min_cells: int = 20
    floor_step_band_px: int = 4
    floor_step_quantile: float = 0.9
    floor_step_k_sigma: float = 4.0

    object_sample_points: int = 1000

    def __post_init__(self) -> None:
        # A misspelt sensor fails where the config is read, not at the first frame.
        from fallguard.depth.sensors import SENSOR_NAMES

        if self.sensor not in SENSOR_NAMES:
            raise InputError(
                "[depth] sensor", f"unknown sensor {self.sensor!r}; one of {SENSOR_NAMES}"
            )

    @overload
    def sigma_z_m(self, z_m: float) -> float: ...
    @overload
    def sigma_z_m(self, z_m: np.ndarray) -> np.ndarray: ...
    def sigma_z_m(self, z_m: float | np.ndarray) -> float | np.ndarray:
        """Depth noise (metres) at depth ``z_m`` (scalar or array, metres; float32 stays
        float32)."""
        if isinstance(z_m, np.ndarray):
            out: np.ndarray = z_m * z_m
            out *= out.dtype.type(self.noise_sigma2_per_m)
            out += out.dtype.type(self.noise_sigma0_m)
            return out
        return self.noise_sigma0_m + self.noise_sigma2_per_m * z_m * z_m

    @classmethod
    def from_toml(cls, path: str | Path, table: str = "depth") -> DepthConfig:
        """Defaults overridden by the ``[depth]`` table (or the top level) of a TOML file."""
        data = read_toml(path, "depth config file")
        return dataclass_from_table(cls, data.get(table, data), str(path), table)
