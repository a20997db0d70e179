"""Settings of the reference smoother (:class:`SmootherParams`): one frozen dataclass, SI units."""

from __future__ import annotations

from dataclasses import dataclass, fields

from smoother.errors import SmootherError


@dataclass(frozen=True)
class SmootherParams:
    """Every setting of :func:`smoother.smooth` (units in the names / comments; defaults measured, see
    ``bench/RESULTS.md``).

    Keyframes and IMU model
        keyframe_hz: keyframe rate (Hz). 2 Hz is as accurate as 10 Hz on walks and far cheaper.
        gyro_noise_density: white gyro noise, rad/s/√Hz (used in the preintegrated IMU factors).
        accel_noise_density: white accelerometer noise, m/s²/√Hz.
        gyro_bias_rw: gyro bias random walk, rad/s/√s (the BetweenFactor on consecutive biases).
        accel_bias_rw: accelerometer bias random walk, m/s²/√s.
        gyro_bias_prior_rad_s: 1-sigma prior on the first gyro bias (rad/s); broad — phones are within ±5 deg/s.
        accel_bias_prior_m_s2: 1-sigma prior on the first accelerometer bias (m/s², 60 mg ≈ 0.6).
        gravity_m_s2: gravity magnitude for ``PreintegrationParams.MakeSharedU`` (ENU, z up).
        preintegration_block_s: samples are collapsed into blocks of this duration (s), two equivalent
            measurements each, before gtsam preintegrates them (the same ΔR, Δv, Δp per keyframe interval,
            :mod:`smoother.preintegrate`; 10× fewer gtsam calls); ``0`` = every sample.

    Gravity-direction factors (specific force direction vs up, windowed over one stride)
        gravity: on/off.
        gravity_window_s: averaging window (s); ``0`` = one stride, estimated from the log's step cadence.
        gravity_sigma_rad: (none, low) acceleration-level sigmas (rad) of the direction; HIGH level = no factor.
        gravity_huber_k: Huber threshold (in sigmas) of the gravity factors.
        saturation_pad_s: no gravity factor whose window comes within this many seconds of a clipped sample.

    Pedestrian pseudo-observations (the paper's limited-range constraint, following the motion's extent)
        velocity_prior: on/off: zero-mean prior on every keyframe velocity (a walker's speed is bounded).
        velocity_sigma_m_s: its sigma (m/s); ``0`` = tuned from the log (stage-1 RMS speed, floored at 0.5).
        velocity_horizontal_factor: in stage 2 the horizontal (n-frame east/north) sigma of the velocity prior
            is this × the vertical one (stage 1, cold, stays isotropic: with a loose prior there two dangling
            walks did not converge). The zero-mean prior treats the keyframe velocities as independent; a walk
            along straight legs has a non-zero, slowly varying mean (velocity correlation time 3–80 s on the
            simulated walks vs 0.5–2.5 s on the tyrex mocap-room walks), so there it pulls the tilt and the
            bias. 5 removes most of that pull on the simulated walks (seeds 0–2: 19 → 31 of 36 within 0.02 deg/s,
            mean RMS 0.0139 → 0.0095), but the two magnetically disturbed tyrex walks need the tight prior
            (Dist_Swinging x −0.01 → −0.55 deg/s; non-running 5 → 3 of 8 within 0.3): default 1
            (bench/RESULTS.md, "Session 2, round 2"). Consider 2–5 for logs walked along open paths.
        pseudo_position: on/off: displacement over each baseline bounded by min(speed × baseline, extent).
        pseudo_position_baselines_s: the baselines (s) of the displacement bounds.
        pseudo_position_speed_m_s: speed (m/s) that sets their sigma; ``0`` = tuned from the log (stage-1 RMS
            speed).
        pseudo_position_extent_factor: extent = this × the stage-1 trajectory's RMS distance from its mean
            position (floored at ``pseudo_position_min_extent_m``); ``0`` = no extent bound.
        pseudo_position_min_extent_m: floor of the extent (m).

    Magnetometer in quasi-static field periods
        mag: on/off.
        mag_sigma_uT: magnetometer noise (µT, 1-sigma per axis).
        mag_per_keyframe: magnetometer factors per keyframe interval (readings placed through the gyro).
        mag_loss: robust loss of stage 2: 'cauchy' | 'huber' | 'none' (stage 1 always uses Huber).
        mag_loss_k: its threshold in sigmas.
        hard_iron: 'estimate' (one constant offset in b, prior around a sphere fit) | 'off' (assume calibrated).
        hard_iron_prior_uT: 1-sigma of the hard-iron prior around its initial value (µT).

    Zero-rate (quasi-static periods)
        zero_rate: on/off (gyro mean over the period = bias; velocity ≈ 0).

    Scale factor
        estimate_gyro_scale: estimate a per-axis gyro scale-factor error s (measured = (1 + s) ω + b) jointly:
            a variable S whose effect on each preintegrated rotation is linearised like the bias (the
            interval's rotation Jacobian weighted by the measured rates), in an outer loop that re-preintegrates
            the scale-corrected gyro. On by default: on the 12 simulated walks (1–3 % scale errors) the worst
            axis drops from 0.44 to 0.03 deg/s; on the real tyrex walks the pass count is unchanged (see
            bench/RESULTS.md, "Smoother", for both tables). Costs ~2× the solve time.
        gyro_scale_prior: 1-sigma prior of s around 0 (dimensionless; consumer gyros are within 1–3 %).
        gyro_misalignment: off-diagonal terms of the gyro matrix estimated with the scale (measured = (I + E) ω
            + b, E = diag(s) + off-diagonals; ignored when ``estimate_gyro_scale`` is False): 'off' (scale only,
            3 parameters), 'symmetric' (+ the 3 symmetric off-diagonals, non-orthogonal sensing axes: 6) or
            'full' (+ all 6 off-diagonals: 9). The antisymmetric part of E is a small rotation of the gyro
            frame against the accelerometer/magnetometer frame: the IMU factors are met exactly by the rotated
            trajectory, so it barely changes the bias and is observed only through the gravity/mag factors
            (0.1 rad / ~0.02 rad per factor against ~0.002 rad) — 'symmetric' estimates what the bias needs.
            Off by default: its resolution on a 2–3 min walk is ~0.3 %, above typical cross-axis errors (the
            simulator's 0.2 %), so on the 12 simulated and 10 real walks it moved error between axes without a
            net gain; a 2 % misalignment is recovered to 0.1–0.2 % (bench/RESULTS.md, "Session 2").
        gyro_misalignment_prior: 1-sigma prior of each off-diagonal term around 0 (dimensionless, rad).
        gyro_scale_outer: maximum outer (re-preintegration) iterations of the scale estimate; stops earlier when
            the scale moves by less than ``gyro_scale_tol``.
        gyro_scale_tol: outer-loop tolerance on the gyro-matrix correction δ (dimensionless; the last δ is still
            applied to first order through the scale-to-bias map: 1e-3 vs 1e-4 moved the bias by <= 0.00025 deg/s).
        gyro_scale_inner_iterations: Gauss–Newton iterations of each outer solve but the last (warm-started,
            each re-linearises the scale map, so the early ones need not converge); the last outer solve, and any
            that has to stop the loop, runs to convergence (up to ``max_iterations``).

    Sigma
        sigma_split_check: split-half consistency of the model: solve each half of the log alone and inflate every
            gyro-bias sigma by f = max(1, rms over axes of (b̄₁ − b̄₂) / √(σ̄₁² + σ̄₂²)) (the halves' disagreement in
            units of their own sigmas; a model error the residuals do not show — e.g. the real walks, where
            χ²/dof < 1 yet the error is 2–10 σ — makes the halves disagree). ≈ ×1.7 the time; logs longer
            than ``window_s`` are not checked. Off by default (see bench/RESULTS.md, "Session 2").
        sigma_split_min_s: logs shorter than twice this (s) are not split.

    Solver
        max_iterations: Gauss–Newton iterations per stage.
        bias_tol_rad_s: stop when no keyframe gyro bias changes by more than this (rad/s; 1e-5 = 0.0006 deg/s,
            30× below the accuracy target: tighter only adds iterations, see bench/RESULTS.md).
        window_s: logs longer than this are solved in overlapping windows of at most this length (s; as few
            as cover the log, of equal length: bounded memory, cost linear in length).
        window_overlap_s: overlap of consecutive windows (s); each keeps its central part.
        time_offsets: estimate and apply mag/accel time offsets against the gyro before anything else.
        initial_tau_s: time constant of the complementary filter that initialises the attitude (s).
    """

    keyframe_hz: float = 2.0
    gyro_noise_density: float = 2.0e-4
    accel_noise_density: float = 2.0e-3
    gyro_bias_rw: float = 5.0e-5
    accel_bias_rw: float = 1.0e-3
    gyro_bias_prior_rad_s: float = 0.2
    accel_bias_prior_m_s2: float = 0.6
    gravity_m_s2: float = 9.80665

    preintegration_block_s: float = 0.1

    gravity: bool = True
    gravity_window_s: float = 0.0
    gravity_sigma_rad: tuple[float, float] = (0.1, 0.3)
    gravity_huber_k: float = 2.0
    saturation_pad_s: float = 0.25

    velocity_prior: bool = True
    velocity_sigma_m_s: float = 0.0
    velocity_horizontal_factor: float = 1.0
    pseudo_position: bool = True
    pseudo_position_baselines_s: tuple[float, ...] = (10.0, 30.0, 90.0)
    pseudo_position_speed_m_s: float = 0.0
    pseudo_position_extent_factor: float = 2.0
    pseudo_position_min_extent_m: float = 3.0

    mag: bool = True
    mag_sigma_uT: float = 1.0
    mag_per_keyframe: int = 2
    mag_loss: str = "cauchy"
    mag_loss_k: float = 3.0
    hard_iron: str = "estimate"
    hard_iron_prior_uT: float = 20.0

    zero_rate: bool = True
    estimate_gyro_scale: bool = True
    gyro_scale_prior: float = 0.03
    gyro_misalignment: str = "off"
    gyro_misalignment_prior: float = 0.01
    gyro_scale_outer: int = 6
    gyro_scale_inner_iterations: int = 15
    gyro_scale_tol: float = 1.0e-3
    sigma_split_check: bool = False
    sigma_split_min_s: float = 30.0

    max_iterations: int = 30
    bias_tol_rad_s: float = 1.0e-5
    window_s: float = 1200.0
    window_overlap_s: float = 120.0
    time_offsets: bool = True
    initial_tau_s: float = 2.0

    def __post_init__(self) -> None:
        positive = (
            "keyframe_hz",
            "gyro_noise_density",
            "accel_noise_density",
            "gyro_bias_rw",
            "accel_bias_rw",
            "gyro_bias_prior_rad_s",
            "accel_bias_prior_m_s2",
            "gravity_m_s2",
            "mag_sigma_uT",
            "pseudo_position_min_extent_m",
            "hard_iron_prior_uT",
            "bias_tol_rad_s",
            "window_s",
            "initial_tau_s",
            "gravity_huber_k",
            "mag_loss_k",
            "gyro_scale_prior",
            "gyro_misalignment_prior",
            "gyro_scale_tol",
            "sigma_split_min_s",
            "velocity_horizontal_factor",
        )
        for name in positive:
            v = getattr(self, name)
            if not (v > 0):
                raise SmootherError(f"SmootherParams.{name} must be > 0, got {v!r}")
        for name in (
            "preintegration_block_s",
            "gravity_window_s",
            "velocity_sigma_m_s",
            "pseudo_position_speed_m_s",
            "pseudo_position_extent_factor",
            "saturation_pad_s",
            "window_overlap_s",
        ):
            if not (getattr(self, name) >= 0):
                raise SmootherError(f"SmootherParams.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.keyframe_hz > 50:
            raise SmootherError(f"SmootherParams.keyframe_hz={self.keyframe_hz} is above 50 Hz; use 1-10 Hz")
        if len(self.gravity_sigma_rad) != 2 or min(self.gravity_sigma_rad) <= 0:
            raise SmootherError(
                f"SmootherParams.gravity_sigma_rad must be two sigmas > 0 (none, low), got {self.gravity_sigma_rad!r}"
            )
        if not self.pseudo_position_baselines_s or min(self.pseudo_position_baselines_s) <= 0:
            raise SmootherError(
                f"SmootherParams.pseudo_position_baselines_s must be baselines > 0 s, got "
                f"{self.pseudo_position_baselines_s!r}"
            )
        if self.mag_loss not in ("cauchy", "huber", "none"):
            raise SmootherError(f"SmootherParams.mag_loss must be 'cauchy', 'huber' or 'none', got {self.mag_loss!r}")
        if self.hard_iron not in ("estimate", "off"):
            raise SmootherError(f"SmootherParams.hard_iron must be 'estimate' or 'off', got {self.hard_iron!r}")
        if self.gyro_misalignment not in ("off", "symmetric", "full"):
            raise SmootherError(
                f"SmootherParams.gyro_misalignment must be 'off', 'symmetric' or 'full', got {self.gyro_misalignment!r}"
            )
        if self.mag_per_keyframe < 1:
            raise SmootherError(f"SmootherParams.mag_per_keyframe must be >= 1, got {self.mag_per_keyframe}")
        if self.gyro_scale_outer < 1:
            raise SmootherError(f"SmootherParams.gyro_scale_outer must be >= 1, got {self.gyro_scale_outer}")
        if self.gyro_scale_inner_iterations < 1:
            raise SmootherError(
                f"SmootherParams.gyro_scale_inner_iterations must be >= 1, got {self.gyro_scale_inner_iterations}"
            )
        if self.max_iterations < 1:
            raise SmootherError(f"SmootherParams.max_iterations must be >= 1, got {self.max_iterations}")
        if self.window_overlap_s * 2 >= self.window_s:
            raise SmootherError(
                f"SmootherParams.window_overlap_s={self.window_overlap_s} must be below half of "
                f"window_s={self.window_s}"
            )

    def as_dict(self) -> dict[str, object]:
        """Plain-data copy (for diagnostics)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
