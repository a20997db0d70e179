"""Settings of the reference smoother (:class:`SmootherParams`): one frozen dataclass, SI units."""

from __future__ import annotations

from dataclasses import dataclass, fields

from smoother.errors import SmootherError


@dataclass(frozen=True)
class SmootherParams:
    """Every setting of :func:`smoother.smooth` (units in the names / comments; defaults measured, see
    ``bench/RESULTS.md``).

    Keyframes and IMU model
        keyframe_hz: keyframe rate (Hz; default 1). Measured (bench/RESULTS.md smoother "Session 5b", with the
            magnetometer factors held at ``mag_per_s``): 1 Hz is as accurate as 2 Hz on the simulated walks (seeds
            0–2: 35 of 36 within 0.02 deg/s either way, mean RMS 0.0063 vs 0.0064), the hour and a 40-min log, and
            ~30 % cheaper (the hour 11.2 → 8.8 s); on the real tyrex walks it gains NoDist_Swinging z (0.38 → 0.28)
            and costs Dist_Swinging x (−0.12 → −0.26 deg/s; x RMS 0.131 → 0.153). 2 Hz was as accurate as 10 Hz
            on a prototype. Everything spacing-dependent is in seconds: the bias random walk (√Δt), the
            displacement baselines, the independent-draw velocity factor √(2 T keyframe_hz); one gravity factor
            and one velocity prior per keyframe.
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
        velocity_speed_axes: which stage-1 speed tunes ``velocity_sigma_m_s`` / ``pseudo_position_speed_m_s``
            when they are 0: '3d' (the RMS keyframe speed), 'horizontal' (its east/north part only) or 'auto'
            (default): 'horizontal' where at least ``velocity_clip_fraction`` of the window's samples are clipped
            (accelerometer or gyro at its range), else '3d'. Why: a clipped sample records the range, not the
            specific force, and a runner's impacts (3–4 g against the Nexus 5's ±2 g) lose the same one-sided part
            every stride, so stage 1's integrated vertical velocity is mostly that error (tyrex RunningPocket /
            RunningHand: 2.0 / 2.7 m/s RMS against 0.4 / 0.9 from the mocap; the 3-D RMS speed 2.95 / 4.32 m/s
            against the mocap's 1.91 / 2.25 loosens the velocity prior and the tilt it holds). Without clipping
            stage 1's vertical velocity is the walker's (0.08–0.37 m/s on the 8 walking logs, mocap 0.04–0.42) and
            the 3-D speed is the right scale of the isotropic prior. Measured (bench/RESULTS.md smoother "Session 6:
            RunningPocket z"): RunningPocket z 0.633 → 0.561 deg/s (limit 0.6), RunningHand within; every log
            below the threshold (the 36 simulated walks, which never clip, the 8 walking tyrex walks, the hour)
            bit-identical; 'horizontal' everywhere moves the sims by ≤ 0.0005 deg/s (worst 0.0345 → 0.0346).
        velocity_clip_fraction: 'auto': the clipped-sample fraction (0–1) from which the horizontal speed is used
            of the gyro-timed samples: tyrex RunningPocket / RunningHand 0.140 / 0.249, BackPocket / FrontPocket
            0.0066 / 0.0032, the other tyrex walks and the 36 simulated walks 0: any value in 0.007–0.14 gives the
            same choice; 0.03 sits a factor ~5 from both ends).
        velocity_horizontal_factor: in stage 2 the horizontal (n-frame east/north) sigma of the velocity prior
            is this × the vertical one (stage 1, cold, stays isotropic: with a loose prior there two dangling
            walks did not converge), or 'auto' (default): chosen from the log. The zero-mean prior treats the
            keyframe velocities as independent; a walk along straight legs has a non-zero, slowly varying mean,
            and there the prior pulls the tilt and the bias. 'auto' measures the travel-direction correlation
            time T from the stage-1 attitude (:func:`smoother.velocity.travel_direction_correlation`: the
            stride-mean horizontal body axis's autocorrelation integral; tyrex mocap-room walks 1.4–2.7 s, the
            slow AR walk 6.4 s, simulated walks 7–46 s) and uses 1 for T <= ``velocity_auto_threshold_s``,
            else ``velocity_auto_factor``. Measured (bench/RESULTS.md, "Session 3"): simulated seeds 0–2
            19 → 31 of 36 within 0.02 deg/s on every axis (mean RMS 0.0139 → 0.0080), real tyrex walks
            unchanged (5 of 8 within 0.3); a fixed 5 gives the sims the same but costs the two magnetically
            disturbed room walks (Dist_Swinging x −0.01 → −0.55 deg/s), which need the tight prior.
        velocity_auto_threshold_s: 'auto': the travel-direction correlation time (s) above which the horizontal
            prior is loosened (between the room walks' <= 2.7 s and the simulated legs' >= 7 s; any value in
            2.7–6.4 s gives the same choice on all 46 measured logs, up to 7.1 s on all but the AR walk).
        velocity_auto_factor: 'auto': the horizontal factor above the threshold; ``0`` (default) = √(2 T
            keyframe_hz), the independent-draw equivalent of a velocity correlated over T (6–14 on the
            simulated walks; a fixed 5 measured the same count, mean RMS 0.0095 vs 0.0091 without the next).
        velocity_auto_displacement: 'auto', when loosened: the displacement bounds' speed and extent are
            multiplied by the same factor (stage 1's trajectory, under the tight prior, understates both on
            straight walks: RMS speed 0.75–0.97 vs 1.34–1.47 m/s true, extent 15–20 m vs 33–110 m; mean RMS
            0.0091 → 0.0080, the real walks unchanged).
        velocity_model: 'prior' (default: the zero-mean prior on every keyframe velocity, above) or
            'gauss_markov': where the horizontal factor is > 1 (loosened by 'auto', or set so, with T measured),
            stage 2 instead gets a Gauss–Markov walking velocity W(i) (east/north) with correlation time T and
            stationary sigma ``velocity_gm_sigma_factor`` × the stage-1 RMS speed, the keyframe velocity being
            V(i) = W(i) + white stride oscillation (sigma: the stage-1 RMS speed). The room walks are unchanged.
            Off by default: on the 36 simulated walks the same as the loose prior (31 of 36, mean RMS 0.0079 vs
            0.0080 deg/s), with one more variable per keyframe (bench/RESULTS.md, "Session 3").
        velocity_straight: where 'auto' loosens the horizontal prior (a straight-leg walk, travel-direction time
            above ``velocity_auto_threshold_s``): 'loosen' (default: the horizontal factor above) or 'off' (stage 2
            has no velocity prior there, vertical included; the displacement bounds stay; not with
            'gauss_markov'). 'off' is not the default: why the prior pulls at any sigma is not understood, and it
            doubles some runs' errors (pocket-indoor 0 y 0.0092 → 0.0187, pocket-indoor 4 x 0.0069 → 0.0182).
            Measured (bench/RESULTS.md, smoother "Session 6c"): on the simulated walks the
            prior, even vertical-only at any sigma 0.3–3 m/s, pulls the bias of a horizontal axis with a small
            sigma (handheld-indoor 2 x 0.0149 deg/s at rms(err/σ) 2.68; 'off' 0.0074 at 1.25); seeds 0–2 worst
            0.0345 → 0.0323 deg/s, run-axes with rms(err/σ) > 1.5 6 → 4; seeds 3–4 22 → 24 of 24 within 0.02,
            pooled 2σ 0.949 → 0.977. Of the tyrex walks only the slow AR walk (travel-direction time 6.4 s; the
            room walks <= 2.7 s) takes it.
        velocity_gm_sigma_factor: 'gauss_markov': W's stationary sigma over the stage-1 RMS speed (the stage-1
            speed understates a straight walk's: 0.75–0.97 vs 1.34–1.47 m/s measured; 1 gave mean RMS 0.0087).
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
        mag_per_keyframe: magnetometer factors per keyframe interval (readings placed through the gyro); ``0``
            (default) = ``mag_per_s`` a second at any keyframe rate: max(1, round(mag_per_s / keyframe_hz)) per
            interval (2 at 2 Hz — the former fixed default —, 4 at 1 Hz), so ``keyframe_hz`` changes the
            discretisation, not how many readings the fields see (bench/RESULTS.md, "Session 5b").
        mag_per_s: magnetometer factors per second when ``mag_per_keyframe`` is 0.
        mag_rotation_jacobian: with the joint gyro matrix, each reading's gyro-integrated rotation from its
            keyframe follows that keyframe's gyro bias and the correction S(0) to first order inside every solve
            (keys B(i), S(0) on the magnetometer factors). Without it those rotations change only when the outer
            loop re-integrates them: the loop converges linearly (each δ step about half the previous one, five
            outer solves on the hour's windows) and to a fixed point that is not the model's optimum (the gradient
            in δ misses the readings' share; bench/RESULTS.md, "Session 4: the hour again").
        mag_loss: robust loss of stage 2: 'cauchy' | 'huber' | 'none' (stage 1 always uses Huber).
        mag_loss_k: its threshold in sigmas.
        mag_join_periods: after stage 1, join time-adjacent QSMF periods whose fields in n (stage-1 attitude)
            agree within ``mag_join_tol_uT`` in vector and magnitude: one field variable for them from stage 2
            on (:mod:`smoother.fields`; the detector splits a uniform field where the reading's dynamic errors
            move its magnitude: tyrex BackPocket y −0.60 → −0.09 deg/s, bench/RESULTS.md "Session 4").
        mag_join_tol_uT: that tolerance (µT), or 'auto' = max(the detector's ``join_tol_uT`` 3 µT, 2 × the median
            RMS scatter of the stage-1 readings about their own period's field).
        mag_join_passes: 1 = the join after stage 1 only; n > 1 = up to n − 1 more joins after stage 2 (the
            detector periods re-joined from scratch with stage 2's attitude; when the grouping changes, stage 2's
            solves run again from their solution with the new field variables). Default 2: tyrex NoDist_Swinging
            10 → 7 fields, z 0.42 → 0.38 deg/s, BackPocket y −0.09 → 0.01; the sims unchanged (bench/RESULTS.md
            "Session 5").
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
            'full' is for measurement. 'auto' (default) decides from the log whether the symmetric terms are in it
            (:func:`smoother.smooth`): after the scale-only outer loop, a warm-started symmetric one; its Wald
            statistic W = m̂ᵀ Cov(m̂)⁻¹ m̂ / (χ²/dof) (~χ²₃ when the symmetric model is right and m = 0) is
            compared with ``gyro_misalignment_threshold``; only if above, the split halves of the log (each
            solved alone, symmetric) measure the model's over-confidence f (as ``sigma_split_check``) and the
            symmetric solution is kept when W / f² is still above the threshold, else the scale-only one. Why
            both: on the real tyrex walks the fitted terms (largest 0.26–3.3 % per walk, disagreeing across
            walks of one phone) are "significant" by the model's own sigmas on 8 of 10 walks (W 38–190) because
            they soak up other errors, and there the halves disagree (f 1.6–6.3; Dist_Swinging W 45 → 1.1,
            FrontPocket 160 → 6); on the simulated walks f = 1 but on four. Measured (bench/RESULTS.md,
            "Session 3b"): simulated seeds 0–2 32 → 35 of 36 within 0.02 deg/s on every axis (mean RMS 0.0080
            → 0.0068; dangling-outdoor 0 / 1 fixed), seeds 3–4 (out of sample) 20 → 22 of 24, real tyrex
            non-running unchanged 5 of 8, BROAD lab logs closer to their rest-phase bias; 'symmetric' always
            gives the sims 35 but costs a real walk (Dist_Swinging x −0.01 → −0.30). Cost: the extra loop (+13 %
            mean time on the sims) and, where W passes, the two halves (real walks ×2.9). The result is in
            ``diagnostics['gyro_misalignment_test']`` (the statistics, the estimate and its sigma, the unchosen
            model's keyframe biases); a log shorter than 2 × ``sigma_split_min_s`` whose W passes keeps the
            scale-only solution (it cannot be checked); a log longer than ``window_s`` is tested on its first
            window and the later windows solve the chosen model (``diagnostics['gyro_misalignment_decided']``).
            A 2 % misalignment is recovered to 0.1–0.2 %
            (bench/RESULTS.md, "Session 2").
        gyro_misalignment_prior: 1-sigma prior of each off-diagonal term around 0 (dimensionless, rad).
        gyro_misalignment_threshold: 'auto': the critical value of the Wald statistic of the symmetric terms
            (χ²₃ quantiles: 11.34 at 0.99, 16.27 at 0.999).
        gyro_misalignment_screen: 'auto': before the symmetric loop, one Gauss–Newton step of the symmetric model
            from the scale-only solution gives a one-step Wald statistic W₁ (m̂ and its covariance from that step's
            elimination); when the step was a full one and W₁ is below this fraction of the threshold, the
            scale-only model is kept without the loop (0 = always the loop). Where the first step is full, W₁ is
            0.93–0.97 of the loop's W; measured: the same decision on all 36 simulated and 10 tyrex walks, 20
            and 2 of them screened (bench/RESULTS.md, "Session 4").
        gyro_scale_outer: maximum outer (re-preintegration) iterations of the scale estimate; stops earlier when
            the scale moves by less than ``gyro_scale_tol``.
        gyro_scale_tol: outer-loop tolerance on the gyro-matrix correction δ (dimensionless; the last δ is still
            applied to first order through the scale-to-bias map: 1e-3 vs 1e-4 moved the bias by <= 0.00025 deg/s).
        gyro_scale_warm_tol: a later window of a long log, whose gyro matrix starts from the previous window's
            converged estimate, also ends its outer loop after a solve whose δ is below this (dimensionless;
            0 = off). The outer loop contracts about quadratically, so the skipped solve only re-linearises
            about a δ already found: measured on the 5 later windows of two long logs, first δ 0.2–1.3 %, the
            skipped solve's δ 0.001–0.026 % (below ``gyro_scale_tol``). On the hour it saves one solve in each of
            windows 1–3 (smoother CPU −1.8 s) and moves keyframe biases by ≤ 0.00025 deg/s (a 40-min pocket
            walk: ≤ 0.0008), RMS not worse (bench/RESULTS.md, "Session 5"). Logs within one window: no effect.
        gyro_scale_inner_iterations: Gauss–Newton iterations of each outer solve but the last (warm-started,
            each re-linearises the scale map, so the early ones need not converge); the last outer solve, and any
            that has to stop the loop, runs to convergence (up to ``max_iterations``).

    Sigma
        sigma_split_check: split-half consistency of the model: solve each half of the log alone and inflate every
            gyro-bias sigma by f = max(1, rms over axes of (b̄₁ − b̄₂) / √(σ̄₁² + σ̄₂²)) (the halves' disagreement in
            units of their own sigmas; a model error the residuals do not show — e.g. the real walks, where
            χ²/dof < 1 yet the error is 2–10 σ — makes the halves disagree). ≈ ×1.7 the time; logs longer
            than ``window_s`` are not checked (their windows' halves differ by the true bias drift, the overlaps
            share their data; they get ``sigma_unit_weight_rw``); with ``gyro_misalignment='auto'`` the halves
            solve the model chosen on the whole log. On by default since session 3 (with ``sigma_unit_weight``:
            simulated seeds 0–2 pooled 2σ coverage 0.977, the tyrex walks 19 of 30 axes within 2σ of the mocap bias, was
            11; bench/RESULTS.md, "Session 3"); ``False`` for speed.
        sigma_split_min_s: logs shorter than twice this (s) are not split.
        sigma_unit_weight: scale every bias sigma by √(χ²/dof) of the solution (the a-posteriori variance of
            unit weight: the factor by which the model's noise is over- or under-stated on this log; applied
            per window, before ``sigma_split_check``). On by default: the simulated walks have χ²/dof ≈ 0.1 (the
            model's noise is ~3× the simulator's) and their pooled 2σ coverage was 1.000; with it 0.947 (0.977 with
            the split check). On the real walks χ²/dof is 0.34–1.34 and the split check carries the honesty.
        sigma_unit_weight_rw: whether that rescaling reaches the gyro-bias random walk ``gyro_bias_rw``: 'scaled'
            (as every other noise model), 'all' (never below the model's walk: where √(χ²/dof) < 1 the marginals
            are taken with the walk's links loosened by it, :mod:`smoother.unit_weight`; the estimate is not
            changed) or 'unchecked' (default: 'all' where the log's sigma gets no split check — logs longer than
            ``window_s``, shorter than 2 × ``sigma_split_min_s``, or ``sigma_split_check`` off —, 'scaled' where it
            does, bit-identical). On 60-s simulated logs (12 scenarios, seeds 0 and 1; too short for the split
            check) 'scaled' gave a pooled 2σ coverage of 0.906 / 0.908, 'all' 0.995 (bench/RESULTS.md, smoother
            "Session 6", lead). χ²/dof measures the readings, not the walk; scaled by
            √0.11 ≈ 0.33 the model's 5e-5 rad/s/√s is an effective 1.6e-5, below the simulator's 2e-5 plus its
            warm-up drift, and where the sigma is set by the walk (long logs) it was over-confident: the
            simulated hour's 2σ coverage 0.98 / 0.95 / 0.82 → 1.00 / 1.00 / 1.00 (rms(err/σ) z 1.49 → 0.67), four
            other 25–40-min walks' worst axis 0.40 / 0.90 / 0.96 / 0.99 → 0.49 / 0.99 / 1.00 / 1.00, the bias
            unchanged, the hour's CPU +0.35 s (bench/RESULTS.md, smoother "Session 6"). 'all' on the 3-minute
            logs: the tyrex walks 29 → 30 of 30 axes within 2σ and 13 → 1 simulated axes with rms(err/σ) > 1.2,
            but the simulated pooled coverage 0.981 → 0.999 (the model's walk is 2.5× the simulator's).
        sigma_residual_correlation: scale every gyro-bias sigma by √c, c ≥ 1 the batch-means factor of the solution's
            residuals in time order (:mod:`smoother.residual_correlation`; readings whose errors are correlated
            over ``residual_correlation_block_s`` carry fewer independent readings than the factors count; the
            estimate is not changed): 'max' (default: the larger of the magnetometer residuals' c, pooled over
            the QSMF fields, and the gravity factors' c), 'mag' (the magnetometer's only) or 'off' (c is still
            reported in ``diagnostics['residual_correlation']``). Applied per window with ``sigma_unit_weight``.
            Measured (bench/RESULTS.md, smoother "Session 5b"): c_mag 1.00–1.07 on the simulated walks (seed 0),
            1.5–6.8 on the tyrex walks; 'mag' took the tyrex axes within 2σ of the mocap bias 22 → 26 of 30.
            The gravity factors' c (1.0–1.95 on the simulated walks at 1 Hz keyframes; above c_mag on one tyrex
            walk, RunningPocket) was not needed while the sigma carried σ_s × |b| (``sigma_measured_bias``);
            without that, 'mag' leaves the sims over-confident (seeds 0–2 pooled 2σ coverage 0.943, seeds 3–4
            0.896) and 'max' gives 0.976 / 0.949, the hour 0.95 / 0.94 / 0.89, tyrex unchanged 29 of 30
            (bench/RESULTS.md, smoother "Session 6").
        residual_correlation_block_s: block length of that factor (s; the tyrex walks' 2σ count is 26 / 26 / 27
            of 30 with 2.5 / 5 / 10 s blocks; the simulated walks' c is ≤ 1.09 for every block up to 10 s).
        residual_correlation_in_halves: the split check's halves apply the factor too (True: the split factor
            then measures what √c leaves unexplained, and the sigma grows by ≈ max(√c, f): tyrex 23 of 30 within
            2σ); False (default): the halves solve in the factors' own sigma and the sigma grows by √c · f.
        sigma_measured_bias: with the gyro matrix, the gyro-bias sigma is that of the reported bias b = M b' (the
            measured gyro's units): its share of the matrix's uncertainty goes with the true rate ω, δb ≈ δB −
            (A − G(b')) δ (:func:`smoother.kinematics.measured_bias_map`). ``False``: the sigma of b' = B − A δ
            scaled by diag(M), whose matrix share goes with the measured rate ω + b', i.e. adds σ_s × |b| even
            at rest (a 1 % scale sigma on a 4 deg/s bias: 0.04 deg/s, though at rest the gyro measures b itself).
            Measured: bench/RESULTS.md smoother "Session 6".

    Solver
        max_iterations: Gauss–Newton iterations per stage.
        predictive_stop: a Gauss–Newton solve also stops after a full step whose successor, predicted at the last
            contraction rate (step_k² / step_{k−1}, after two full steps), is below ``bias_tol_rad_s``: it saves
            the iteration that only confirms convergence. On by default: the 36 simulated walks move by ≤ 0.0001
            deg/s and the tyrex walks by < 0.001, the hour takes 27 instead of 36 iterations (bench/RESULTS.md,
            "Session 4"). ``False``: every solve ends on a step below the tolerance.
        early_bias_tol_factor: the solves that another solve always follows (stage 1; an outer scale solve whose
            δ is still above ``gyro_scale_tol``) stop at ``bias_tol_rad_s`` × this; a solve that ends the outer
            loop continues on its graph to ``bias_tol_rad_s``. 1 = every solve to the final tolerance.
        bias_tol_rad_s: stop when no keyframe gyro bias changes by more than this (rad/s; 1e-5 = 0.0006 deg/s,
            30× below the accuracy target: tighter only adds iterations, see bench/RESULTS.md).
        window_s: logs longer than this are solved in overlapping windows of at most this length (s; as few
            as cover the log, of equal length: bounded memory, cost linear in length).
        window_overlap_s: overlap of consecutive windows (s); each keeps its central part.
        time_offsets: estimate and apply mag/accel time offsets against the gyro before anything else.
        initial_tau_s: time constant of the complementary filter that initialises the attitude (s).
    """

    keyframe_hz: float = 1.0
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
    velocity_speed_axes: str = "auto"
    velocity_clip_fraction: float = 0.03
    velocity_horizontal_factor: float | str = "auto"
    velocity_auto_threshold_s: float = 4.5
    velocity_auto_factor: float = 0.0
    velocity_auto_displacement: bool = True
    velocity_model: str = "prior"
    velocity_straight: str = "loosen"
    velocity_gm_sigma_factor: float = 2.0
    pseudo_position: bool = True
    pseudo_position_baselines_s: tuple[float, ...] = (10.0, 30.0, 90.0)
    pseudo_position_speed_m_s: float = 0.0
    pseudo_position_extent_factor: float = 2.0
    pseudo_position_min_extent_m: float = 3.0

    mag: bool = True
    mag_sigma_uT: float = 1.0
    mag_per_keyframe: int = 0
    mag_per_s: float = 4.0
    mag_rotation_jacobian: bool = True
    mag_loss: str = "cauchy"
    mag_loss_k: float = 3.0
    mag_join_periods: bool = True
    mag_join_tol_uT: float | str = "auto"
    mag_join_passes: int = 2
    hard_iron: str = "estimate"
    hard_iron_prior_uT: float = 20.0

    zero_rate: bool = True
    estimate_gyro_scale: bool = True
    gyro_scale_prior: float = 0.03
    gyro_misalignment: str = "auto"
    gyro_misalignment_prior: float = 0.01
    gyro_misalignment_threshold: float = 16.27
    gyro_misalignment_screen: float = 0.5
    gyro_scale_outer: int = 6
    gyro_scale_inner_iterations: int = 15
    gyro_scale_tol: float = 1.0e-3
    gyro_scale_warm_tol: float = 0.02
    sigma_split_check: bool = True
    sigma_split_min_s: float = 30.0
    sigma_unit_weight: bool = True
    sigma_residual_correlation: str = "max"
    residual_correlation_block_s: float = 5.0
    sigma_unit_weight_rw: str = "unchecked"
    residual_correlation_in_halves: bool = False
    sigma_measured_bias: bool = True

    max_iterations: int = 30
    early_bias_tol_factor: float = 1.0
    predictive_stop: bool = True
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
            "gyro_misalignment_threshold",
            "gyro_scale_tol",
            "early_bias_tol_factor",
            "sigma_split_min_s",
            "velocity_auto_threshold_s",
            "velocity_gm_sigma_factor",
            "residual_correlation_block_s",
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
            "velocity_auto_factor",
            "gyro_misalignment_screen",
            "gyro_scale_warm_tol",
        ):
            if not (getattr(self, name) >= 0):
                raise SmootherError(f"SmootherParams.{name} must be >= 0, got {getattr(self, name)!r}")
        vh = self.velocity_horizontal_factor
        if isinstance(vh, str):
            if vh != "auto":
                raise SmootherError(
                    f"SmootherParams.velocity_horizontal_factor must be 'auto' or a number > 0, got {vh!r}"
                )
        elif isinstance(vh, bool) or not isinstance(vh, (int, float)) or not (vh > 0):
            raise SmootherError(f"SmootherParams.velocity_horizontal_factor must be 'auto' or a number > 0, got {vh!r}")
        jt = self.mag_join_tol_uT
        if isinstance(jt, str) or isinstance(jt, bool) or not isinstance(jt, (int, float)) or not (jt > 0):
            if jt != "auto":
                raise SmootherError(f"SmootherParams.mag_join_tol_uT must be 'auto' or a number > 0 (µT), got {jt!r}")
        jp = self.mag_join_passes
        if isinstance(jp, bool) or not isinstance(jp, int) or not 1 <= jp <= 5:
            raise SmootherError(f"SmootherParams.mag_join_passes must be an integer 1-5, got {jp!r}")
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
        if self.velocity_straight not in ("loosen", "off"):
            raise SmootherError(
                f"SmootherParams.velocity_straight must be 'loosen' or 'off', got {self.velocity_straight!r}"
            )
        if self.velocity_speed_axes not in ("3d", "horizontal", "auto"):
            raise SmootherError(
                "SmootherParams.velocity_speed_axes must be '3d', 'horizontal' or 'auto', got "
                f"{self.velocity_speed_axes!r}"
            )
        if not 0 < self.velocity_clip_fraction <= 1:
            raise SmootherError(
                f"SmootherParams.velocity_clip_fraction must be in (0, 1], got {self.velocity_clip_fraction!r}"
            )
        if self.velocity_model not in ("prior", "gauss_markov"):
            raise SmootherError(
                f"SmootherParams.velocity_model must be 'prior' or 'gauss_markov', got {self.velocity_model!r}"
            )
        if self.gyro_misalignment not in ("off", "symmetric", "full", "auto"):
            raise SmootherError(
                "SmootherParams.gyro_misalignment must be 'off', 'symmetric', 'full' or 'auto', got "
                f"{self.gyro_misalignment!r}"
            )
        if self.sigma_unit_weight_rw not in ("scaled", "unchecked", "all"):
            raise SmootherError(
                "SmootherParams.sigma_unit_weight_rw must be 'scaled', 'unchecked' or 'all', got "
                f"{self.sigma_unit_weight_rw!r}"
            )
        if self.sigma_residual_correlation not in ("off", "mag", "max"):
            raise SmootherError(
                "SmootherParams.sigma_residual_correlation must be 'off', 'mag' or 'max', got "
                f"{self.sigma_residual_correlation!r}"
            )
        if self.mag_per_keyframe < 0:
            raise SmootherError(
                f"SmootherParams.mag_per_keyframe must be >= 1 (or 0 = mag_per_s a second), got {self.mag_per_keyframe}"
            )
        if not self.mag_per_s > 0:
            raise SmootherError(f"SmootherParams.mag_per_s must be > 0 (readings a second), got {self.mag_per_s}")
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

    @property
    def mag_readings_per_keyframe(self) -> int:
        """The magnetometer factors per keyframe interval (``mag_per_keyframe``, or from ``mag_per_s``)."""
        if self.mag_per_keyframe > 0:
            return int(self.mag_per_keyframe)
        return max(1, round(self.mag_per_s / self.keyframe_hz))

    def as_dict(self) -> dict[str, object]:
        """Plain-data copy (for diagnostics)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
