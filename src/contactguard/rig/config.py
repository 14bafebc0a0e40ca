"""The simulated rig (config group ``sim``).

Every physical constant, noise level and artefact of the simulator is here,
with its unit in the name. Defaults follow the design notes (DESIGN.md, "The
rig and its simulator") and the paper's rig: a 35 mm NiTi tube (6 mm OD, 4 mm
ID) bent by two antagonistic cables, 3 fibres x 3 FBG nodes at 100 Hz, an
overhead camera at 30 Hz. docs/rig.md explains where each value comes from.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from contactguard.section import Section


class RodConfig(Section):
    """The CM as a planar chain of ``n_joints`` rotational joints."""

    n_joints: int = Field(default=40, ge=30, le=60)
    length_mm: float = Field(default=35.0, gt=0)
    outer_diameter_mm: float = Field(default=6.0, gt=0)
    inner_diameter_mm: float = Field(default=4.0, ge=0)
    # Effective bending stiffness of the notched tube at the base; stiffens
    # linearly to (1 + distal_stiffening) times that at the tip.
    ei_n_m2: float = Field(default=1.5e-3, gt=0)
    distal_stiffening: float = Field(default=0.5, ge=0)
    # Per-joint relative spread of EI (manufacturing): the reason the CM is
    # not constant curvature even without stiffening.
    stiffness_spread: float = Field(default=0.03, ge=0, le=0.3)
    # Residual (rest) bend per joint, degrees, standard deviation.
    rest_angle_spread_deg: float = Field(default=0.05, ge=0)

    @model_validator(mode="after")
    def _tube(self) -> RodConfig:
        if self.inner_diameter_mm >= self.outer_diameter_mm:
            raise ValueError("sim.rod.inner_diameter_mm must be smaller than sim.rod.outer_diameter_mm")
        return self


class CableConfig(Section):
    """Two antagonistic cables on stroke-controlled DC motors."""

    lever_arm_mm: float = Field(default=2.5, gt=0)
    # Axial stiffness of each cable between motor and tip (a stiff spring).
    stiffness_n_per_m: float = Field(default=2.0e4, gt=0)
    pretension_n: float = Field(default=5.0, ge=0)
    # Motor current limit: above it the motor stalls and the cable tension stays here.
    max_tension_n: float = Field(default=40.0, gt=0)
    # Capstan friction coefficient (per radian of wrap); 0 turns it off.
    capstan_mu: float = Field(default=0.1, ge=0, le=1.0)
    # Load-cell noise on the recorded tensions.
    tension_noise_n: float = Field(default=0.05, ge=0)


class SolverConfig(Section):
    """Quasi-static Newton solve per frame."""

    # 1e-7 rad per joint is ~70x below what the FBG noise resolves.
    tol_rad: float = Field(default=1e-7, gt=0)
    max_iter: int = Field(default=50, ge=1)


class MaterialConfig(Section):
    """Contact penalty of one obstacle material.

    Force at a contact point of the rod: ``stiffness * d`` plus a viscous
    branch ``viscous_stiffness * max(d - x_v, 0)`` where ``x_v`` follows the
    indentation ``d`` with time constant ``relax_time_s`` (a standard linear
    solid: foam's loading/unloading hysteresis).
    """

    stiffness_n_per_m: float = Field(gt=0)
    viscous_stiffness_n_per_m: float = Field(default=0.0, ge=0)
    relax_time_s: float = Field(default=1.0, gt=0)
    # Reflectance in the overhead camera (0 black .. 1 as the white background).
    albedo: float = Field(ge=0, le=1)
    # Whether touching it warms the fibres (a hand does).
    warms: bool = False


def _default_materials() -> dict[str, MaterialConfig]:
    return {
        "abs": MaterialConfig(stiffness_n_per_m=1.0e5, albedo=0.25),
        "gelatin": MaterialConfig(stiffness_n_per_m=3.0e2, albedo=0.40),
        "foam": MaterialConfig(
            stiffness_n_per_m=1.5e2, viscous_stiffness_n_per_m=4.0e2, relax_time_s=0.8, albedo=0.33
        ),
        "hand": MaterialConfig(stiffness_n_per_m=1.5e3, albedo=0.30, warms=True),
    }


class FbgConfig(Section):
    """The FBG sensor and its interrogator."""

    rate_hz: float = Field(default=100.0, gt=0)
    # Channel layout: one channel per (fibre, node); 4 fibres or 4 nodes is a change here.
    fibre_angles_deg: list[float] = Field(default_factory=lambda: [0.0, 120.0, 240.0], min_length=1)
    node_positions_mm: list[float] = Field(default_factory=lambda: [8.0, 17.5, 27.0], min_length=1)
    # Distance of each fibre core from the sensor's neutral axis.
    core_offset_mm: float = Field(default=0.1, gt=0)
    grating_length_mm: float = Field(default=3.0, gt=0)
    # Angle of the bending plane in the sensor's cross-section, and the
    # per-node twist of the sensor (standard deviation; fixed per rig).
    bend_plane_deg: float = 0.0
    twist_spread_deg: float = Field(default=2.0, ge=0)
    # Base (Bragg) wavelengths: node n of every fibre at base + n * spacing,
    # plus a per-grating manufacturing offset (standard deviation).
    base_wavelength_nm: float = Field(default=1535.0, gt=0)
    grating_spacing_nm: float = Field(default=12.0, gt=0)
    base_spread_nm: float = Field(default=0.2, ge=0)
    # The interrogator loses a peak that leaves base +- this window.
    window_half_width_nm: float = Field(default=6.0, gt=0)
    photoelastic: float = Field(default=0.22, ge=0, lt=1)
    fibre_cte_per_k: float = Field(default=0.55e-6)
    thermo_optic_per_k: float = Field(default=6.7e-6)
    # The NiTi wire the fibres are bonded to: its expansion strains the fibre.
    substrate_cte_per_k: float = Field(default=11.0e-6)
    # Axial stiffness EA of the tube that carries the cable compression.
    axial_stiffness_n: float = Field(default=7.85e5, gt=0)
    # Strain-transfer gain of each grating: 1 +- U(min, max), fixed per rig.
    gain_mismatch_min: float = Field(default=0.01, ge=0)
    gain_mismatch_max: float = Field(default=0.03, ge=0)
    noise_pm: float = Field(default=1.0, ge=0)
    random_loss_prob: float = Field(default=1e-4, ge=0, le=1)
    # Ambient temperature: a session starts at N(0, offset) K from the
    # reference and drifts linearly at U(min, max) K/min with a random sign,
    # plus a slow wobble (Ornstein-Uhlenbeck, this standard deviation, 30 s).
    ambient_offset_k: float = Field(default=1.0, ge=0)
    drift_k_per_min_min: float = Field(default=0.1, ge=0)
    drift_k_per_min_max: float = Field(default=1.0, ge=0)
    drift_wobble_k: float = Field(default=0.05, ge=0)
    # A touching hand warms nodes near the touch by up to this much.
    hand_warming_k: float = Field(default=2.0, ge=0)
    warm_time_s: float = Field(default=4.0, gt=0)
    cool_time_s: float = Field(default=10.0, gt=0)
    warm_width_mm: float = Field(default=6.0, gt=0)

    @model_validator(mode="after")
    def _ranges(self) -> FbgConfig:
        if self.gain_mismatch_max < self.gain_mismatch_min:
            raise ValueError("sim.fbg.gain_mismatch_max must be >= sim.fbg.gain_mismatch_min")
        if self.drift_k_per_min_max < self.drift_k_per_min_min:
            raise ValueError("sim.fbg.drift_k_per_min_max must be >= sim.fbg.drift_k_per_min_min")
        return self


class CameraConfig(Section):
    """The overhead camera (a top view of the bending plane)."""

    rate_hz: float = Field(default=30.0, gt=0)
    width_px: int = Field(default=320, ge=32)
    height_px: int = Field(default=240, ge=32)
    px_per_mm: float = Field(default=3.0, gt=0)
    # Pixel of the CM's base (where the tube leaves the mount); the mount is a
    # dark block from there down to the image's bottom edge.
    base_px: tuple[float, float] = (160.0, 210.0)
    mount_width_mm: float = Field(default=16.0, gt=0)
    encoding: Literal["jpeg", "png"] = "jpeg"
    jpeg_quality: int = Field(default=85, ge=10, le=100)
    # Illumination of the white background (grey level at the centre),
    # vignetting (fractional fall-off at the corners), and a linear gradient
    # across the width of up to +- this many grey levels (random per session).
    illumination: float = Field(default=205.0, gt=0, le=255)
    vignetting: float = Field(default=0.25, ge=0, lt=1)
    gradient_grey: float = Field(default=15.0, ge=0)
    gain_jitter: float = Field(default=0.01, ge=0)
    blur_sigma_px: float = Field(default=1.0, ge=0)
    noise_grey: float = Field(default=2.0, ge=0)
    cm_albedo: float = Field(default=0.27, ge=0, le=1)
    # The tube is metallic: a brighter stripe along its axis.
    cm_highlight_albedo: float = Field(default=0.38, ge=0, le=1)
    mount_albedo: float = Field(default=0.22, ge=0, le=1)
    # Camera clock against the interrogator: latency N(latency, spread) ms and
    # drift +-N(drift, spread) ppm, random per session (meta.extra["camera_clock"]).
    latency_ms: float = 45.0
    latency_spread_ms: float = Field(default=10.0, ge=0)
    drift_ppm: float = 40.0
    drift_spread_ppm: float = Field(default=15.0, ge=0)
    frame_drop_prob: float = Field(default=0.002, ge=0, lt=1)


class DriveConfig(Section):
    """How the operator drives the CM into (and past) an obstacle."""

    # Bend speed of the commanded angle, deg/s, U(min, max) per stroke.
    speed_deg_s: tuple[float, float] = (10.0, 60.0)
    pause_s: tuple[float, float] = (0.0, 1.5)
    # Hit strokes go past the commanded angle of first contact by U(min, max) degrees.
    overdrive_deg: tuple[float, float] = (3.0, 25.0)
    # Stroke kinds: hit, near miss (stop at U(0.5, 0.95) of the contact angle),
    # and a sweep to the far side (misses).
    p_hit: float = Field(default=0.6, ge=0, le=1)
    p_near_miss: float = Field(default=0.2, ge=0, le=1)
    far_side_deg: tuple[float, float] = (20.0, 75.0)
    max_bend_deg: float = Field(default=95.0, gt=0)


class UnseenSet(Section):
    """``count`` sessions of ``duration_s`` each against ``material`` at new places."""

    material: str
    count: int = Field(ge=0)
    duration_s: float = Field(gt=0)


def _default_unseen() -> list[UnseenSet]:
    return [
        UnseenSet(material="gelatin", count=10, duration_s=60.0),
        UnseenSet(material="foam", count=8, duration_s=60.0),
        UnseenSet(material="abs", count=12, duration_s=40.0),
        UnseenSet(material="hand", count=5, duration_s=60.0),
    ]


class SimConfig(Section):
    seed: int = Field(ge=0)
    # Offline set: one hard oval obstacle at this many random places, one session each.
    placements: int = Field(ge=1)
    offline_material: str = "abs"
    offline_duration_s: float = Field(default=114.0, gt=0)
    # Offline sessions (of offline_duration_s) in which a stylus of the offline
    # material presses on the held CM from either side: contacts on the outer
    # side of the bend, which no fixed obstacle gives. 0: the paper's protocol.
    offline_probe_sessions: int = Field(default=3, ge=0)
    # Offline sessions of free sweeps with the obstacle removed (offline_free_duration_s
    # each): free motion over the whole bend range on both sides, so that no bend
    # is "contact" by itself in the offline data. 0: the paper's protocol.
    offline_free_sessions: int = Field(default=2, ge=0)
    offline_free_duration_s: float = Field(default=90.0, gt=0)
    unseen: list[UnseenSet] = Field(default_factory=_default_unseen)
    # Worker processes over sessions.
    workers: int = Field(default=2, ge=1)
    rod: RodConfig = RodConfig()
    cables: CableConfig = CableConfig()
    solver: SolverConfig = SolverConfig()
    materials: dict[str, MaterialConfig] = Field(default_factory=_default_materials)
    fbg: FbgConfig = FbgConfig()
    camera: CameraConfig = CameraConfig()
    drive: DriveConfig = DriveConfig()

    @model_validator(mode="after")
    def _materials_known(self) -> SimConfig:
        names = [self.offline_material] + [u.material for u in self.unseen]
        for name in names:
            if name not in self.materials:
                raise ValueError(f"sim material {name!r} is not in sim.materials ({', '.join(self.materials)})")
        half = self.fbg.grating_length_mm / 2
        for s in self.fbg.node_positions_mm:
            if not half <= s <= self.rod.length_mm - half:
                raise ValueError(
                    f"sim.fbg.node_positions_mm: a grating at {s} mm does not lie on the {self.rod.length_mm} mm rod"
                )
        return self
