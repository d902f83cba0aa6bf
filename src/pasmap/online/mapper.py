"""The online occlusion mapper: sensor frames in, world-frame occupancy estimates out.

One object holds the state: the world-aligned log-odds grid around the ego and one ring buffer
per track. :meth:`OcclusionMapper.update` checks the whole frame first and changes state only
once everything is computed, so a bad frame leaves the mapper exactly as it was.

Per frame:

1. the standard grid from the measured ranges (0.9 / 0.1 / 0.5 in log-odds) in the world grid;
2. every tracked vehicle whose estimate has settled over a full feature window is an observed
   driver (nearest to the ego first, at most ``max_drivers``): its posterior is computed in its
   own frame with the fitted model exactly as the batch pipeline does, and split into its prior
   and its evidence (posterior minus that prior, in log-odds), both resampled into the world grid;
3. the drivers are combined (:mod:`pasmap.online.fusion_rules`: log-odds sum or
   Dempster-Shafer; the map prior enters once, each driver adds its evidence) and change only
   cells the ego cannot see;
4. "one_shot": the map is that frame's result; "filtered": each cell's log-odds decays towards
   the prior with time constant ``tau``, cells the lidar observes are reset to the measurement,
   driver evidence is added with gain ``1 - exp(-dt / tau)`` and hidden cells are clamped to
   OctoMap's [0.12, 0.97].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pasmap.approach import APPROACH_FEATURE_SETS
from pasmap.errors import PasmapError
from pasmap.geometry import world_from_body_points
from pasmap.grid import GridGeometry
from pasmap.imputation import PeopleAsSensors
from pasmap.lidar import CellState
from pasmap.logodds import log_odds_from_probability, probability_from_log_odds
from pasmap.online.config import MapperConfig
from pasmap.online.frames import SensorFrame, check_frame
from pasmap.online.fusion_rules import dempster_shafer, log_odds_sum
from pasmap.online.resample import block_index, resample_into_world
from pasmap.online.standard import BeamEnds, beam_ends, cell_states_from_ranges
from pasmap.online.tracks import TrackBuffers
from pasmap.pipeline import driver_grid
from pasmap.trajectory import AgentKind

__all__ = ["DriverEvidence", "MapEstimate", "OcclusionMapper"]


@dataclass(frozen=True)
class DriverEvidence:
    """What one observed driver contributed to a frame.

    Attributes
    ----------
    track_id : str
    pose : (x_m, y_m, heading_rad)
        The tracked pose that places its grid.
    geometry : GridGeometry
        Its driver-frame grid.
    features : ndarray of shape (n_features,)
        Window features from the track buffer (with the approach summaries for a model that
        reads them).
    evidence_log_odds : ndarray of shape geometry.shape
        Posterior log-odds of a hidden cell minus the driver's own prior.
    prior_log_odds : ndarray of shape geometry.shape
        That prior: the model's log-odds of a hidden cell before the driver's evidence.
    posterior : ndarray of shape geometry.shape or None
        In "one_shot" mode, the driver-frame posterior exactly as
        :meth:`pasmap.imputation.PeopleAsSensors.posterior` gives it for the ego's scan in this
        frame (the batch pipeline's map); None in "filtered" mode.
    """

    track_id: str
    pose: tuple[float, float, float]
    geometry: GridGeometry
    features: NDArray[np.float64]
    evidence_log_odds: NDArray[np.float64]
    posterior: NDArray[np.float64] | None
    prior_log_odds: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class MapEstimate:
    """The mapper's output for one frame, on the world-aligned grid around the ego.

    Attributes
    ----------
    time_s : float
    geometry : GridGeometry
        The world grid (its frame is the world frame).
    log_odds : ndarray of shape geometry.shape
        Fused occupancy log-odds.
    standard_log_odds : ndarray of shape geometry.shape
        The ego-only, one-shot standard grid.
    cell_states : ndarray of shape geometry.shape, int8
        :class:`pasmap.lidar.CellState` codes of this frame's scan.
    drivers : tuple of DriverEvidence
    ego_pose : (x_m, y_m, heading_rad)
    """

    time_s: float
    geometry: GridGeometry
    log_odds: NDArray[np.float64]
    standard_log_odds: NDArray[np.float64]
    cell_states: NDArray[np.int8]
    drivers: tuple[DriverEvidence, ...]
    ego_pose: tuple[float, float, float]

    @property
    def probability(self) -> NDArray[np.float64]:
        """Fused occupancy probability, shape geometry.shape."""
        return probability_from_log_odds(self.log_odds)

    @property
    def standard(self) -> NDArray[np.float64]:
        """Standard-grid probability (ego only), shape geometry.shape."""
        return probability_from_log_odds(self.standard_log_odds)

    @property
    def hidden(self) -> NDArray[np.bool_]:
        """Cells the ego cannot see in this frame."""
        return np.asarray(self.cell_states == CellState.UNKNOWN)


def _readonly(a: NDArray[np.float64]) -> NDArray[np.float64]:
    a.flags.writeable = False
    return a


class OcclusionMapper:
    """Online people-as-sensors occupancy mapping in the world frame.

    Parameters
    ----------
    model : PeopleAsSensors
        A fitted model (for example :meth:`PeopleAsSensors.load`).
    config : MapperConfig, optional

    Raises
    ------
    PasmapError
        If the model is not fitted or was fitted on another driver grid.
    """

    def __init__(self, model: PeopleAsSensors, config: MapperConfig | None = None) -> None:
        self.model = model
        self.config = config or MapperConfig()
        cfg = self.config
        shape = getattr(model, "grid_shape_", None)
        reference = driver_grid(cfg.driver_grid, 4.5)
        if shape is None:
            raise PasmapError("OcclusionMapper needs a fitted model (fit it or load a saved one)")
        if tuple(shape) != reference.shape:
            raise PasmapError(
                f"the model was fitted on a {tuple(shape)} driver grid, MapperConfig.driver_grid gives {reference.shape}"
            )
        ism = cfg.inverse_sensor_model
        self._ism = ism
        self._l0 = float(ism.log_odds[CellState.UNKNOWN])
        self._state_log_odds = ism.log_odds
        lo, hi = cfg.clamp_probability
        self._clamp = (float(log_odds_from_probability(lo)), float(log_odds_from_probability(hi)))
        self._unknown = np.full(reference.shape, CellState.UNKNOWN, dtype=np.int8)
        n = cfg.n_cells_side
        self._n = n
        self._lattice_m = (np.arange(n) + 0.5) * cfg.resolution_m
        self._driver_geometry: dict[float, GridGeometry] = {}
        # For a table model (k-means actionlets + EmpiricalCellModel) a hidden cell's posterior
        # depends on the features only through the actionlet: cache it per actionlet.
        self._per_action = (
            getattr(model, "encoder_", None) is not None
            and type(getattr(model, "sensor_model_", None)).__name__ == "EmpiricalCellModel"
        )
        self._evidence_by_action: dict[int, NDArray[np.float64]] = {}
        self._one_driver_cache: dict[
            tuple[int, int], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
        ] = {}
        self._approach = model.config.feature_set in APPROACH_FEATURE_SETS
        self._hidden_prior = _readonly(np.asarray(model.prior_log_odds(self._unknown, ism), dtype=float))
        self.reset()

    def reset(self) -> None:
        """Forget the map and every track."""
        cfg = self.config
        self._time_s: float | None = None
        self._origin_ij: tuple[int, int] | None = None
        self._log_odds: NDArray[np.float64] | None = None
        self._buffers = TrackBuffers(int(cfg.track_capacity), cfg.max_gap_s, cfg.track_timeout_s, cfg.tracker)

    @property
    def time_s(self) -> float | None:
        """Time of the last accepted frame (None before the first)."""
        return self._time_s

    def _geometry_for(self, length_m: float) -> GridGeometry:
        geometry = self._driver_geometry.get(length_m)
        if geometry is None:
            geometry = self._driver_geometry[length_m] = driver_grid(self.config.driver_grid, length_m)
        return geometry

    def _shifted_excess(self, origin_ij: tuple[int, int]) -> NDArray[np.float64]:
        """The previous log-odds less the prior on the grid at ``origin_ij`` (0 in new cells: the prior less itself)."""
        n = self._n
        out = np.zeros((n, n))
        if self._log_odds is None or self._origin_ij is None:
            return out
        dj = origin_ij[0] - self._origin_ij[0]
        di = origin_ij[1] - self._origin_ij[1]
        if abs(di) >= n or abs(dj) >= n:
            return out
        np.subtract(
            self._log_odds[max(di, 0) : n - max(-di, 0), max(dj, 0) : n - max(-dj, 0)],
            self._l0,
            out=out[max(-di, 0) : n - max(di, 0), max(-dj, 0) : n - max(dj, 0)],
        )
        return out

    def update(self, frame: SensorFrame) -> MapEstimate:
        """Take one frame; return the map estimate at its time.

        Raises
        ------
        PasmapError
            For a bad frame (ranges of the wrong length or NaN, a non-finite pose, time not
            increasing, an unknown agent kind, ...); the mapper's state is then unchanged.
        """
        cfg = self.config
        check_frame(frame, cfg.lidar.n_beams, self._time_s)
        saved_buffers = self._buffers.copy()
        try:
            estimate, log_odds, origin_ij = self._compute(frame)
        except Exception:
            self._buffers = saved_buffers
            raise
        self._time_s = float(frame.time_s)
        self._log_odds = log_odds
        self._origin_ij = origin_ij
        return estimate

    def _compute(self, frame: SensorFrame) -> tuple[MapEstimate, NDArray[np.float64], tuple[int, int]]:
        cfg = self.config
        res, n = cfg.resolution_m, self._n
        ego = (float(frame.ego_x_m), float(frame.ego_y_m), float(frame.ego_heading_rad))
        origin_ij = (int(math.floor(ego[0] / res)) - n // 2, int(math.floor(ego[1] / res)) - n // 2)
        geometry = GridGeometry((origin_ij[0] * res, origin_ij[1] * res), res, (n, n))
        # Relative to the ego in float32 (world coordinates may be large; offsets are < 100 m).
        xs = (geometry.origin_xy_m[0] - ego[0] + self._lattice_m)[None, :].astype(np.float32)
        ys = (geometry.origin_xy_m[1] - ego[1] + self._lattice_m)[:, None].astype(np.float32)
        sweep = beam_ends(frame.ranges_m, np.array(ego[:2]), ego[2], cfg.lidar)
        states = cell_states_from_ranges(sweep, cfg.lidar, geometry, (0.0, 0.0, 0.0), xs, ys, relative=True)
        standard = self._state_log_odds.take(states)
        hidden = states == CellState.UNKNOWN

        self._buffers.update(float(frame.time_s), frame.agents)
        crosswalk = frame.crosswalk if frame.crosswalk is not None else cfg.crosswalk
        drivers: list[DriverEvidence] = []
        if crosswalk is not None and cfg.max_drivers > 0:
            candidates = []
            for tid, buffer in self._buffers.tracks.items():
                if buffer.kind != AgentKind.VEHICLE or buffer.last_time_s != frame.time_s:
                    continue
                features = buffer.features(cfg.window, crosswalk, self._approach)
                if features is None:
                    continue
                pose = buffer.pose()
                candidates.append(
                    (math.hypot(pose[0] - ego[0], pose[1] - ego[1]), tid, pose, features, buffer.length_m)
                )
            candidates.sort(key=lambda c: (c[0], c[1]))
            for _, tid, pose, features, length in candidates[: cfg.max_drivers]:
                drivers.append(self._driver(sweep, tid, pose, features, length))

        if len(drivers) == 1 and cfg.fusion == "log_odds_sum":
            evidence = self._one_driver_evidence(drivers[0], geometry)
        elif drivers:
            evidence = self._fused_evidence(drivers, geometry)
        else:
            evidence = np.zeros((n, n))
        # Evidence (fused log-odds relative to the unknown prior) is exactly 0 where no driver
        # covers a cell, so it can be applied to every hidden cell without a coverage mask.
        if cfg.mode == "one_shot":
            log_odds = np.where(hidden, self._l0 + evidence, standard)
        else:
            if self._time_s is None:
                decay = 0.0
            else:
                decay = math.exp(-(float(frame.time_s) - self._time_s) / cfg.memory_time_constant_s)
            gain = cfg.evidence_gain if cfg.evidence_gain is not None else 1.0 - decay
            # l0 + decay (memory - l0) + gain evidence, clipped, in place on the fresh arrays.
            log_odds = self._shifted_excess(origin_ij)
            np.multiply(decay, log_odds, out=log_odds)
            np.add(self._l0, log_odds, out=log_odds)
            np.add(log_odds, np.multiply(gain, evidence, out=evidence), out=log_odds)
            lo, hi = self._clamp
            np.minimum(np.maximum(log_odds, lo, out=log_odds), hi, out=log_odds)
            np.putmask(log_odds, ~hidden, standard)
        estimate = MapEstimate(
            time_s=float(frame.time_s),
            geometry=geometry,
            log_odds=_readonly(log_odds),
            standard_log_odds=_readonly(standard),
            cell_states=states,
            drivers=tuple(drivers),
            ego_pose=ego,
        )
        return estimate, log_odds, origin_ij

    def _fused_evidence(self, drivers: list[DriverEvidence], geometry: GridGeometry) -> NDArray[np.float64]:
        """The drivers' fused log-odds relative to the unknown prior on the world grid (0 where none covers)."""
        cfg = self.config
        posteriors, priors = [], []
        for d in drivers:
            prior = d.prior_log_odds if d.prior_log_odds is not None else self._hidden_prior
            priors.append(resample_into_world(prior, d.geometry, d.pose, geometry)[0])
            posteriors.append(resample_into_world(prior + d.evidence_log_odds, d.geometry, d.pose, geometry)[0])
        if cfg.fusion == "log_odds_sum":
            fused = log_odds_sum(np.stack(posteriors), np.stack(priors))
        else:
            prob = dempster_shafer(np.stack(posteriors), np.stack(priors), cfg.ds_ignorance)
            fused = np.where(np.isnan(prob), np.nan, log_odds_from_probability(np.nan_to_num(prob, nan=0.5)))
        return np.asarray(np.where(np.isnan(fused), 0.0, fused - self._l0))

    def _one_driver_evidence(self, d: DriverEvidence, geometry: GridGeometry) -> NDArray[np.float64]:
        """The fused evidence of a single driver under the log-odds sum, computed on its block only.

        With one driver :func:`log_odds_sum` is ``prior + (posterior - prior)`` where it covers
        a cell and NaN elsewhere (its mean of one prior is that prior, its sum of one evidence
        that evidence): the values of :meth:`_fused_evidence`, without the world-sized stacks.
        """
        evidence = np.zeros((self._n, self._n))
        found = block_index(d.geometry, d.pose, geometry)
        if found is None:
            return evidence
        where, flat, inside = found
        prior = d.prior_log_odds if d.prior_log_odds is not None else self._hidden_prior
        evidence[where] = np.where(
            inside, self._one_driver_values(prior, d.evidence_log_odds).take(flat, mode="clip"), 0.0
        )
        return evidence

    def _one_driver_values(self, prior: NDArray[np.float64], evidence: NDArray[np.float64]) -> NDArray[np.float64]:
        """Per driver cell, flat: ``p + (q - p) - l0`` for ``p`` the prior and ``q = p + evidence`` (0 where NaN).

        The block's values are these, read at the block's source cells (every operation is per
        cell, so it makes no difference whether it comes before or after the reading). Kept for
        read-only inputs (the per-actionlet evidence and the hidden prior), which cannot change.
        """
        key = (id(prior), id(evidence))
        cached = self._one_driver_cache.get(key)
        if cached is not None and cached[0] is prior and cached[1] is evidence:
            return cached[2]
        p = prior.reshape(-1)
        fused = p + ((prior + evidence).reshape(-1) - p)
        values = np.where(np.isnan(fused), 0.0, fused - self._l0)
        if not (prior.flags.writeable or evidence.flags.writeable):
            if len(self._one_driver_cache) >= 64:
                self._one_driver_cache.clear()
            self._one_driver_cache[key] = (prior, evidence, values)
        return values

    def _driver(
        self,
        sweep: BeamEnds,
        tid: str,
        pose: tuple[float, float, float],
        features: NDArray[np.float64],
        length_m: float,
    ) -> DriverEvidence:
        cfg, model = self.config, self.model
        geometry = self._geometry_for(length_m)
        ism = self._ism
        if cfg.mode == "one_shot":
            centres = world_from_body_points(geometry.cell_centers_xy_m(), *pose)
            driver_states = cell_states_from_ranges(sweep, cfg.lidar, geometry, pose, centres[..., 0], centres[..., 1])
            both = model.posterior(np.stack([features, features]), np.stack([driver_states, self._unknown]), ism)
            posterior, hidden_posterior = both[0], both[1]
            evidence = log_odds_from_probability(hidden_posterior) - self._hidden_prior
        else:
            posterior = None
            evidence = self._hidden_evidence(features)
        return DriverEvidence(tid, pose, geometry, features, evidence, posterior, self._hidden_prior)

    def _hidden_evidence(self, features: NDArray[np.float64]) -> NDArray[np.float64]:
        """Posterior log-odds of a hidden cell minus the model's prior of it, shape of the driver grid."""
        model = self.model
        if not self._per_action:
            post = model.posterior(features[None], self._unknown[None], self._ism)[0]
            return log_odds_from_probability(post) - self._hidden_prior
        action = int(model.actions(features[None])[0])
        cached = self._evidence_by_action.get(action)
        if cached is None:
            post = model.posterior(features[None], self._unknown[None], self._ism)[0]
            cached = self._evidence_by_action[action] = _readonly(log_odds_from_probability(post) - self._hidden_prior)
        return cached
