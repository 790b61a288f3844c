"""Parameters of the geometric segmenter (:class:`atap.perception.masks.GeometricSegmenter`)."""

from __future__ import annotations

from dataclasses import dataclass

from atap.config_io import DictConfig
from atap.errors import ConfigError


@dataclass(frozen=True)
class GeometricSegmenterConfig(DictConfig):
    """Parameters of :class:`GeometricSegmenter` (metres)."""

    voxel_size: float = 0.004
    """Voxel edge for downsampling before RANSAC/DBSCAN; every pixel inherits its voxel's cluster."""
    plane_distance: float = 0.008
    """RANSAC inlier distance for fitting the support plane (then refined by least squares)."""
    table_margin: float = 0.005
    """Points lower than this above the support plane (or below it) are removed as table; raise it
    for noisy sensors, at the cost of the objects' lowest few millimetres."""
    ransac_iterations: int = 500
    """RANSAC draws of the support plane (:func:`atap.geometry.planes.ransac_plane`, 3 points each)."""
    max_plane_tilt_deg: float = 25.0
    """The support plane's normal must be within this angle of base +z."""
    plane_attempts: int = 3
    """Planes tried (largest first) until a horizontal one is found."""
    require_plane: bool = True
    """No horizontal plane -> PerceptionError when True, else segment without removing a plane."""
    max_height: float = 0.5
    """Points higher than this above the support plane are ignored (not tabletop objects)."""
    cluster_eps: float = 0.015
    """DBSCAN neighbourhood radius: objects closer than this merge into one cluster."""
    cluster_min_points: int = 8
    """DBSCAN min voxels within cluster_eps for a core point; sparser voxels are noise."""
    max_chroma: float | None = 0.06
    """Neighbouring voxels whose chromaticities (r, g, b)/(r+g+b) differ by more than this never link, so
    touching objects of different colour split (:mod:`atap.perception.rgbd_clustering`); None: depth only."""
    plane_sigma_k: float = 3.0
    """The table margin is at least this many robust σ (1.4826 MAD) of the plane inliers' residuals: the
    sensor's own noise at the table, measured in the frame, so no sensor model is assumed."""
    hint_radius: float = 0.015
    """With a registered target model (:meth:`GeometricSegmenter.hint_target`), clusters with at least
    ``hint_share`` of their points within this distance (m) of the model form the target."""
    hint_share: float = 0.5
    """See ``hint_radius``."""
    base_margin: float = 0.005
    """Target points more than this (m) below the registered model's lowest point are the support under it
    and leave the target mask (``GeometricSegmenter._off_model_base``)."""
    rescore_on_pedestal: bool = True
    """First frame: a cluster whose registered model leaves a pedestal under it (a rail merged with the
    knife or scissors resting on it; ``GeometricSegmenter._pedestal``) is also scored without it, and keeps
    the better score."""
    pedestal_share: float = 0.05
    """The part under the model is a pedestal only with at least this share of the cluster's points ..."""
    pedestal_ratio: float = 0.6
    """... and a length and a width of at most this share of the rest's (narrower than the object on it), or
    a width of at most this share and a centre within ``pedestal_inset`` of the rest's middle (a long rail)."""
    pedestal_inset: float = 0.75
    """A long pedestal's centre lies within this share of the rest's half width from its middle line: under
    the object's inner three quarters, where a rail is and an object's own side face (at its outline) is not."""
    pedestal_height_ratio: float = 1.0
    """A pedestal is no taller (98th minus 2nd percentile of its z) than this share of the rest's length: a
    rail is lower than the knife on it is long, a stand's column taller than what its plate shows. With it,
    ``benchmarks/bench_localisation.py`` on dev 0–99 places one more scissors first mask (seed 15) and
    moves no other (``docs/results/localisation_pedestal_height``)."""
    merge_gap: float = 0.10
    """First frame: clusters within this distance (m) of the chosen target join it when their union scores
    higher (a target split by an occluder or a colour edge). 10 cm spans a mug's height, between the rim and
    the base that a stand's plate leaves visible, and a stand's column between the two pieces of a knife. On
    dev 0–99 (``benchmarks/bench_localisation.py``, ``docs/results/localisation_merge_gap10``) it places one
    more mug and one more knife first mask than 6 cm and loses none; 6 cm placed 2 more of 200 knives and
    scissors than 3 cm (``docs/results/localisation_merge_gap``)."""
    bridge_hidden: bool = True
    """First frame: a cluster farther than ``merge_gap`` from the target, up to the category's longest
    plausible length (:data:`~atap.perception.size_prior.SIZE_PRIORS`), may join it too when the gap between
    them is hidden from the camera (:func:`~atap.perception.fragments.hidden_gap`): a knife whose middle a box
    hides shows as a handle and a tip 12-18 cm apart."""
    bridge_margin: float = 0.01
    """Depth margin (m) of the hidden-gap test: a gap sample is hidden when the measured surface on its pixel
    lies more than this in front of it, and seen through when it lies more than this behind it; 1 cm is
    above 3 sigma of the sensor profiles' depth noise at 1 m."""
    max_merges: int = 2
    """At most this many clusters join the first frame's target."""
    merge_seeds: int = 3
    """How many of the best-scoring clusters start a merge (see ``merge_gap``)."""
    min_cluster_pixels: int = 40
    """Clusters covering fewer pixels are dropped, counted at 360x240 (:data:`REFERENCE_PIXELS`; scaled by
    the image area at other resolutions, so 360 px at 1080x720)."""
    track_radius: float | None = 0.05
    """After the first frame, the cluster whose centroid is nearest the last target centroid
    (within this radius) is the target; None scores every frame afresh."""
    track_crop: float | None = 0.03
    """After the first frame, a tracked target cluster more than ``merge_ratio`` times its registered model's
    extent (length, width or height) has a neighbour merged into it (a wall or a box next to it, of a colour
    clustering could not tell apart). It keeps only its points within this distance (m) of the model, twice
    ``hint_radius``, and the rest becomes a non-target object. None: tracked clusters are kept whole."""
    merge_ratio: float = 1.5
    """See ``track_crop``: a cluster of one object seen in part is no larger than the model of the whole."""
    seed: int = 0
    """Seed of the support plane's RANSAC (a numpy Generator: the same frame gives the same plane)."""

    def __post_init__(self) -> None:
        if self.track_crop is not None and not self.track_crop > 0:
            raise ConfigError(f"GeometricSegmenterConfig.track_crop must be > 0 or None, got {self.track_crop}")
        for name in ("voxel_size", "plane_distance", "table_margin", "cluster_eps", "max_height", "hint_radius",
                     "hint_share", "merge_gap", "bridge_margin", "base_margin", "pedestal_share", "pedestal_ratio",
                     "pedestal_inset", "pedestal_height_ratio", "merge_ratio"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"GeometricSegmenterConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("max_merges", "merge_seeds"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 0):
                raise ConfigError(f"GeometricSegmenterConfig.{name} must be an int >= 0, got {getattr(self, name)!r}")
        for name in ("ransac_iterations", "plane_attempts", "cluster_min_points"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"GeometricSegmenterConfig.{name} must be >= 1, got {getattr(self, name)}")
