"""Parameters of the real-time EKF (one frozen dataclass, documented defaults and units)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

from filter.errors import FilterError

DEG = math.pi / 180.0


@dataclass(frozen=True)
class FilterParams:
    """Settings of :class:`filter.GyroCalibrationEKF` and :func:`filter.run` (SI units; angles in rad).

    Sensor noise (white, continuous-time densities):

    - ``gyro_noise``: gyro angle random walk, rad/s/√Hz (default 3e-4 ≈ 0.017 deg/s/√Hz, phone class).
    - ``accel_noise``: accelerometer velocity random walk, m/s²/√Hz.
    - ``mag_noise_uT``: magnetometer white noise per sample, µT (1-sigma).

    First-order Gauss–Markov error states (METHOD.md eq. 3): ``*_tau_s`` correlation time (s; ``inf`` makes
    it a random walk), ``*_drive`` the driving-noise density (unit/√s), ``*_sigma0`` the initial 1-sigma (P0).

    - gyro bias b_g (rad/s): sigma0 5 deg/s (paper Table 1), drive 1e-4 rad/s/√s (the simulated phones drift
      ~2e-5; the rest stands for walking-acceleration errors the accelerometer update does not model).
    - ``gyro_bias_drive_white`` (default **5e-5** rad/s/√s; None = off, the drive is always ``gyro_bias_drive``;
      bench/RESULTS.md Filter "Session 6"): the bias drive where the magnetometer innovations are white. The
      1e-4 stands for walking-motion errors the updates do not model; their fingerprint is time-correlated
      innovations (the correlation factor c of the long window, ``mag_shrink_window``: 1.1–1.3 on the clean sims,
      1.8–2.9 on the real Nexus 5 walks). Once that window is full, after each accepted magnetometer update the
      drive is ``gyro_bias_drive`` · (``gyro_bias_drive_white`` / ``gyro_bias_drive``)^w with the whiteness weight
      w = clip((``mag_shrink_white_max`` − c) / (``mag_shrink_white_max`` − 1), 0, 1)
      (:func:`filter.model.white_drive`): white → 5e-5 (a datasheet-class thermal drift, 0.02 deg/s/°C × 1–2 °C
      over a 2-minute walk ≈ 0.3–0.6e-4), correlated (c ≥ 2) → 1e-4 unchanged. Measured: sims (seeds 0/1) 15 →
      18 of 20 meeting runs honest, pooled rms(err/σ) 0.78/0.79/0.76 → 0.89/0.95/0.87, worst axis after 50 s
      0.058 → 0.054 deg/s mean; held-out seed 2 honest 1 → 4 of 11 (but backpack-indoor 2, already
      over-confident with white innovations, x 1.80 → 2.26); the tyrex walks 9 of 10 bit-identical (w = 0),
      NoDist_AR within 0.004 deg/s. Needs ``mag_shrink_window`` > 0 (and ``mag_nis_window`` > 0); diagnostics
      ``gyro_bias_drive`` / ``mag_whiteness`` give the drive and w at the end.
    - accel bias b_a (m/s²): sigma0 60 mg, drive 1e-4 m/s²/√s.
    - gyro / accel scale factors s_g, s_a (dimensionless): sigma0 3 % / 2 %, drive 1e-6/√s (phone gyros have
      scale-factor errors of 1–3 %; with 1 % the filter was overconfident and a swinging device's rate leaked
      into the bias).
    - every tau defaults to ``inf`` (the random-walk limit of the Gauss–Markov model): a phone's gyro bias has a
      turn-on value of several deg/s, and a finite tau pulls the predicted estimate toward zero (with 3600 s,
      about 0.7 % of the bias over a minute on a synthetic log). Give a finite tau for the paper's GM form.

    ``gyro_scale_gain`` (default 1 = the ordinary EKF, i.e. off; bench/RESULTS.md "Session 2, round 2"): a
    factor on the gain rows of the three gyro scale factors in the magnetometer, pseudo-position/velocity and
    zero-rate updates — a partial Schmidt update (0 = Schmidt *consider* states: kept in P, so the bias σ
    carries their uncertainty, but never corrected by those updates); P is then updated in the Joseph form,
    valid for that suboptimal gain. The accelerometer update always keeps the full gain (a factor there
    measured no effect). Rationale: while walking steadily a scale error × the mean body rate (coning, turns)
    looks like a bias. Measured with 0.3: sims 14 of 24 meet the targets (13 with 1), σ less overconfident
    on the real walks (rms(err/σ) x 9.2 → 5.6), all-axis RMS 0.36 → 0.34 deg/s, but some walks get worse
    (FrontPocket y 0.44 → 0.68) and a hand-turned synthetic log's z bias 0.02 → 0.04 deg/s — so not the
    default.

    Gyro misalignment (an extension of the paper's 21 states, **on by default** — measured in bench/RESULTS.md
    "Session 2: misalignment states"; ``use_gyro_misalignment=False`` gives the paper's 21-state model): six more
    error states hold the off-diagonal terms N of the gyro's axis matrix, gyro = (diag(1 + s_g) + N) ω + b_g
    (:mod:`filter.state`), random constants by default (``gyro_mis_tau_s`` inf, drive ``gyro_mis_drive``
    1e-6/√s), prior 1-sigma ``gyro_mis_sigma0`` 0.5 % (phone gyros: cross-axis sensitivity of a few 0.1 %, which
    × a 3 rad/s swing is ~1 deg/s of rate the 21 states cannot absorb; 0.25 % / 1 % measured no better).

    Initial attitude uncertainty ``att_sigma0_rad`` (roll/pitch: 3 deg — the start-up window integrates the
    gyro with its bias unknown, about bias × 0.5 s of tilt, plus walking accelerations) and
    ``heading_sigma0_rad``; initial velocity
    ``vel_sigma0_m_s``; position ``pos_sigma0_m``.

    Updates (each can be switched off). The update defaults (rates, sigmas, window, pseudo-position factor,
    T2 = 1.0 m/s², the 2 rad/s rate gate) were tuned by hand on the simulated scenarios and the ten tyrex walks
    that bench/RESULTS.md scores them on, so those figures are optimistic.

    - pseudo-position (eq. 5) every ``pseudo_period_s``: the position change over that period is observed as
      zero, with a 1-sigma tuned from the INS position change over the previous ``pseudo_tune_periods`` periods
      times ``pseudo_sigma_factor``, clipped to [``pseudo_sigma_min_m``, ``pseudo_sigma_max_m``]; plus a
      pseudo-velocity v_n = 0 with 1-sigma ``pseudo_vel_sigma_m_s`` (bounded walking speed). A walker's
      displacement is persistent, not white noise, so the factor is 5 (with 1, a steady walk pulled the
      velocity toward zero and tilted the attitude: handheld outdoors did not converge).
    - accelerometer (eqs. 6–8), ``accel_mode='window'`` (default): the specific force rotated to n and averaged
      over ``accel_window_s`` (about a stride) observes −g_n with 1-sigma ``accel_window_sigma`` (m/s² per axis;
      the true mean acceleration over 1 s of simulated walking is 0.15–0.45 m/s² rms) — walking accelerations
      alternate and the velocity is bounded, so the mean is what carries the tilt
      (:func:`filter.model.h_accel_window`). With ``accel_window_dynamics`` (default) the model keeps the
      in-window attitude error dynamics: ψ(t) = ψ_end − ∫_t^end C_g (δb_g + diag(ω̂) δs_g) dτ, so H also has
      gyro-bias and gyro-scale columns (a swinging arm's tangential/centripetal force correlates with the
      scale-factor attitude error; without them the update mis-attributed that to tilt and bias). Windows
      holding a saturated sample, or whose rms bias-corrected
      rate exceeds ``accel_max_rate`` (rad/s), are skipped. ``accel_mode='sample'``: the paper's per-sample form
      at most ``accel_update_hz`` times a second, on one sample; the level Δa = |‖f‖ − g| selects R: Δa <
      ``accel_t1`` → (``accel_sigma_static``)², T1 ≤ Δa < T2 → the attitude part of P mapped to the measurement
      times ``accel_k`` plus ``accel_sigma_low``², Δa ≥ ``accel_t2`` → no update; saturated samples and a
      bias-corrected rate above ``accel_max_rate`` suppress it (its walking 'noise' is strongly correlated, which
      made the per-sample form overconfident).
    - magnetometer (eqs. 9–10) in causal QSMF periods at ``mag_update_hz``: the reference field in n is captured
      from the first ``mag_capture_samples`` samples of each period; R = (``mag_noise_uT``² + ``mag_sigma_floor_uT``² +
      (``mag_sync_sigma_s`` |ω̂ × C̃ᵀ m_ref|)²) — the last term is the residual magnetometer/gyro time-sync
      error (after the latency estimate) and the magnetometer's own lag, which a rotating (swinging) device
      turns into a field error; with ``mag_sync_sigma_white_s`` (s; default **0.0075**; None = off) that σ_t
      follows the long magnetometer window's whiteness weight w like the gyro-bias drive: ``mag_sync_sigma_s`` ·
      (``mag_sync_sigma_white_s`` / ``mag_sync_sigma_s``)^w (a sync error on a rotating device makes the
      innovations time-correlated; white ones say it is smaller than 0.03 s, which at 2.5 rad/s is 3–4 µT of
      R). Measured (bench/RESULTS.md Filter "Session 6c"): sims seeds 0/1 still 20 meet (18 honest), worst axis
      after 50 s 0.054 → 0.047 deg/s mean, 0.285 → 0.257 max (dangling-indoor 1 0.193 → 0.084), pooled σ
      honesty unchanged; held-out seed 2 11 (4) → 12 (6) of 12; the tyrex walks unchanged (w = 0);
      ``mag_average_white`` (default **on**, with ``mag_shrink_min_fill`` 60; bench/RESULTS.md Filter "Session 7" and
      the lead's "Session 7: the averaging on by default"): where the full long window's
      whiteness weight w is > 0, every magnetometer sample between two updates enters the update: each
      sample j is rotated into the update epoch's body frame by the attitude increment, C̃_kᵀ C̃_j (m_j − ĥ) + ĥ,
      and the mean of the n samples replaces the single one, with the white part of R divided by n^w
      ((``mag_noise_uT``² + ``mag_sigma_floor_uT``²) / n^w; the sync term is not: a time-sync error is common to
      the samples) and the mean body rate C̃_kᵀ mean(C̃_j ω̂_j) in the sync term and the lag model. The sums
      restart when another update (pseudo position/velocity, accelerometer, zero rate) moved the state between
      two samples, so each sample moves by the gyro's increment only; a few flops per sample, the update rate
      stays ``mag_update_hz``. At w = 0 (the real walks, a disturbed field) and until the window is full (also
      with ``mag_shrink_min_fill``) the update is the single sample as before. Measured: sims seeds 0/1 20 → 22
      of 24 meet, 18 → 17 honest, worst axis after 50 s 0.047 → 0.041 deg/s mean; held-out seed 2 12 of 12,
      6 → 2 honest (smaller errors, σ not as much: under-confident); tyrex 8 of 8 (9 of 10 bit-identical);
      +0.03–0.05 µs per gyro sample on the hour; with ``mag_shrink_min_fill`` 60 (the default pair, main with
      F15's σ factor): sims seeds 0/1 22 of 24 meet (14 honest: 18 before; the misses under-confident), worst
      axis after 50 s 0.047 → 0.029 mean, 0.257 → 0.114 max, pooled within 2σ 0.978/0.957/0.980; seed 2 12 of
      12 (6 honest, as before), 0.030 → 0.018 mean; tyrex 8 of 8, same summary; ``False`` = the single sample;
      an innovation whose NIS exceeds ``mag_gate_nis`` is rejected (disturbance; 10.83 = χ²₁ 99.9 %, use
      16.27 with ``mag_mode='full'``). ``mag_mode='heading'`` (the default before session 3) uses only the field
      component a heading change moves (:func:`filter.model.h_mag_heading`): the reference is captured with the
      current tilt error, and the full 3-D model (eq. 10, ``'full'``) would make that error fight the accelerometer
      update and leak into the x/y bias. After ``mag_recapture_after`` consecutive NIS rejections the reference
      is captured again (the field moved within the detected period, or the heading drifted).
    - ``mag_join_periods`` (default **on** since session 5; bench/RESULTS.md "Session 4b: one field across split
      QSMF periods" and "Session 5";
      ``mag_mode='relative'`` only): the causal QSMF detector splits one uniform field into many periods on real
      walks (the reading's dynamic errors move |m − h| by a few µT; 25–125 joined splits in ~2 min on the tyrex walks),
      and each split recaptures the reference, so the relative update only sees the rotation within a piece.
      With the switch the clone is held over a gap (no update uses it there), and when a new period starts within
      ``mag_join_gap_s`` (2.5 s, the offline detector's close_gap + window + step window) of the last in-period
      sample, its captured field (n, the filter's attitude) is compared with the held reference
      (:func:`filter.model.join_field`): vector and magnitude within max(``mag_join_tol_uT`` (3 µT, the detector's
      join tolerance), ``mag_join_scatter_k`` (3) × the running RMS of the accepted relative-update innovations
      |ν| (forgetting 100 updates)), capped at ``mag_join_tol_max_uT`` (8 µT) → the old clone and reference are
      kept (diagnostics ``mag_joins``); otherwise (a real change of field) the new capture becomes the clone as
      before. The NIS recapture (``mag_recapture_after``) and the gate are unchanged. The cap matters: the
      innovation RMS on a swinging or disturbed walk is 4–6 µT, so without it the tolerance reaches 10–35 µT and
      joins real field changes (Dist_Swinging, dangling-indoor 1). Measured with the switch on (k 3 / cap 8 are
      the best of a sweep on the same walks): tyrex non-running all-axis RMS 0.28 → 0.16 deg/s, 6 → 7 of 8 within
      0.3, all 10 walks 0.32 → 0.18; sims 18 → 17 of 24 (phoning-indoor 1 crosses 0.1 deg/s by 0.009 at 140 s),
      held-out seed 2 unchanged. It was off in session 4 because of that sim and because the real-walk result is
      sensitive to the setting (neighbouring settings 0.19–0.23). With ``mag_shrink_window`` and
      ``accel_nis_window`` (session 5) the sim cost is gone (sims 20 of 24 meet, 15 honest, with or without the
      join; phoning-indoor 1 converges at 43 s), and every neighbouring setting measured beats the switch off
      (k 2.5 / cap 10: 6 of 8 within 0.3, all-axis 0.17 / 0.21 deg/s against 0.27 off; k 3 / cap 8: 7 of 8,
      0.15, rms(err/σ) y 3.0 → 1.8), so it is on.
    - ``mag_join_spread_max_uT`` (default **6 µT**, inf = off; bench/RESULTS.md Filter "Session 5b") with
      ``mag_join_spread_tau_s`` (5 s): no join while the log's recent spread of |m| — the exponentially weighted
      standard deviation over every magnetometer sample (time constant ``mag_join_spread_tau_s``, corrected for its
      start-up, :func:`filter.model.spread_ok`) — is at or above it. In a magnetically disturbed place the field
      also turns at nearly constant magnitude (Dist_Texting: the mocap-frame field's heading turns ~70° across one
      1-s split at 52 µT), which the vector/magnitude test cannot tell from the filter's own heading drift; the
      joined reference then drags the heading and the z bias. The spread separates the tyrex walks cleanly (5-s
      EW SD of |m| ≤ 4.2 µT on every NoDist walk, 5–86 µT on the Dist walks at most times): non-running within
      0.3 deg/s 7 → 8 of 8 (Dist_Texting z 0.41 → −0.05; Dist_Swinging x −0.10 → +0.26, its joins 27 → 5),
      all-axis RMS 0.146 → 0.129; the NoDist walks and the sims (seeds 0/1) unchanged. Dist_Swinging x is sensitive
      to the setting (0.35–0.50 at τ 3 / 7 s or 4 µT).
    - ``mag_mode='relative'`` (**default**; bench/RESULTS.md "Session 3: relative-attitude magnetometer update"):
      stochastic cloning. At each capture the reference field's error δm = [m̂_ref×] ψ(t0) (+ the capture noise, variance
      (``mag_noise_uT``² + ``mag_sigma_floor_uT``²) / ``mag_capture_samples``) joins the state with its
      cross-covariance, propagated with the transition afterwards; each update observes the full 3-D field,
      ``y = C_nbᵀ (m̂_ref − δm)`` (:func:`filter.model.h_mag_relative`, gate ``mag_rel_gate_nis``, χ²₃ 99.9 %),
      i.e. the rotation since the capture ψ(t) − ψ(t0) — the gyro integration error (bias × interval, scale ×
      swing angle) — and not the absolute tilt/heading, so the capture-time tilt error no longer leaks into
      x/y. A new clone at each QSMF period (and NIS recapture), and every ``mag_clone_interval_s`` (default
      ``inf``: one per period; 1–5 s measured worse, the bias information grows with the interval). Extra states
      with it: ``mag_lag_state`` — the residual magnetometer lag dτ (s, after ``time_offsets``; σ0
      ``mag_lag_sigma0_s``, drive ``mag_lag_drive`` s/√s): the sample saw the field τ earlier,
      ``(I + τ [ω×]) m_b``; ``mag_hard_iron_state`` — the residual hard iron δh (µT, b; σ0
      ``mag_hard_iron_sigma0_uT`` = 3 µT, the measured spread between the Nexus 5's own estimate and the fitted
      one; drive ``mag_hard_iron_drive`` µT/√s), ``y = … + h``, which does not rotate and would otherwise read
      as attitude. The extra states are held beside P (``Snapshot.P`` is still the 21/27-state block).
    - clipped accelerometer samples (``Stream.saturated``) in **sustained clipping**: the specific force beyond
      the range is unknown, so every gyro step while the latest accelerometer sample is clipped *and* at least
      ``accel_sat_min_fraction`` (default 0.05) of the accelerometer samples of the last ``accel_sat_window_s``
      (default 2 s; causal) are clipped adds ``accel_sat_vel_noise``² · dt ((m/s)²; m/s/√s; default 20: each
      clipped 5 ms sample adds (1.4 m/s)², i.e. the velocity forgets — the missing force is systematic, one-signed
      every stride, and white noise of its physical size (≈ 1 m/s/√s) measured no help) to the velocity variance,
      so the pseudo-position/velocity updates correct the velocity instead of tilting the attitude and driving
      the gyro scale/bias (bench/RESULTS.md "Session 3c": on the Nexus 5's ±2 g running walks, 12–23 % of samples
      clipped, the pseudo-velocity NIS was 5–16 for 3 dimensions, the gyro scale estimates reached +8 %, the
      accelerometer bias −3 m/s², and the final bias errors 1–1.8 deg/s; with the rule the all-10-walk RMS is
      0.55 → 0.33 deg/s). Sporadic clipping (pocket walks: ≤ 5-sample runs, ≤ 3 % of any 2 s) is left alone: the
      force lost there is small (≤ 0.04 m/s per run), and the noise on those samples cost NoDist_FrontPocket y
      0.71 → 0.97 deg/s. ``accel_sat_min_fraction`` 0 applies the noise on every clipped sample (the session-3
      option); ``accel_sat_vel_noise`` 0 switches it off. ``None`` (default) resolves by ``mag_mode``
      (:attr:`FilterParams.sat_vel_noise`): 20 with 'relative', 0 with 'heading' / 'full' — those modes have no
      tilt information while running once the velocity is decoupled (measured RunningHand y/z −3.8/−4.0 deg/s
      with 20 in 'heading', −0.2/+0.07/−0.7 with 0).
    - zero rate (eq. 11) in causal quasi-static periods: the mean gyro over ``zero_rate_samples`` samples observes
      b_g with R = gyro white noise of the mean + ``zero_rate_floor``² (residual sway, rad/s).

    Innovation-based R (bench/RESULTS.md "Session 2"): with ``mag_nis_window`` (default 20 updates, 0 = off) or
    ``accel_nis_window`` (accelerometer window updates; default **20**, 0 = off; bench/RESULTS.md "Session 5": with
    the correlation factor below it acts only where the accelerometer NIS is large, the swinging real walks'
    4.2–5.1 for 3 dimensions: NoDist_Swinging z 0.87 → 0.80 deg/s, all-axis RMS 0.28 → 0.27; in the sims, NIS
    ~0.6, 22 of 24 runs are bit-identical, two move by ≤ 0.013 deg/s; 10 / 15 / 30 measured the same within 0.01)
    = N > 0, the R of each update is its
    nominal R0 times α = clip((Σ νᵀν − Σ tr(H P Hᵀ)) / Σ tr(R0), ``nis_adapt_min``, ``nis_adapt_max``) over the
    previous N accepted updates of that kind (covariance matching, causal; α = 1 until N updates have been seen;
    ``nis_adapt_min`` 1 = R is only ever inflated):
    innovations larger than the model predicts (disturbed field indoors, time-correlated errors) weaken the
    update and widen σ. On the real walks the mean NIS is already at or below its dimension, so covariance
    matching alone is idle there.
    ``nis_corr_block`` (default **5** updates, 0/1 = off; bench/RESULTS.md "Session 4"): α is also multiplied by
    the correlation factor of the window's standardised innovations ν/√diag S
    (:func:`filter.model.innovation_correlation_factor`: mean |Σ over a block of B consecutive updates|² /
    (B · mean |ν/√S|²), ≥ 1; white = 1, AR(1) with lag-1 ρ → (1 + ρ)/(1 − ρ)) — B updates then count as
    B / factor independent ones, so time-correlated field errors are not averaged down as if white. Measured on
    the default-run magnetometer innovations (10 Hz): factor 1.1–1.3 on the outdoor sims, 1.8–2.9 on the real
    Nexus 5 walks (a body moving through the field's gradients), 3.5 on a disturbed indoor sim; the Nexus 5's
    white magnetometer noise equals the sims' (0.4 µT from second differences of |m|), so the white part
    cannot tell them apart, the correlation can. With only 20 updates in the window the factor is a noisy
    estimate (4 independent blocks of 5).
    ``sigma_corr_block`` (default **20** accepted magnetometer updates, 0/1 = off; bench/RESULTS.md Filter "Session
    7: the reported σ from the innovations' block NIS"): the *reported* gyro-bias σ (``Track`` ``sigma_*``,
    ``Snapshot.sigma_g``) is the filter's √P times √(k_B^(1 − w)) (:func:`filter.model.correlation_sigma_factor`),
    with k_B ≥ 1 the NIS of block sums of the long magnetometer window's standardised innovations
    (``mag_shrink_window`` updates, blocks of B = ``sigma_corr_block``, 2 s at 10 Hz;
    :func:`filter.model.block_nis`: mean |Σ_B u|² / (B · dim), 1 for innovations white with the S the filter
    assumes) and w that window's whiteness weight (block ``nis_corr_block``, as for ``gyro_bias_drive_white``); 1
    until ``mag_shrink_min_fill`` updates are in (the window so far until it is full: measured on the headline's
    real recordings, the EKF's share of epochs within 2σ of the truth indoor 0.948/0.761/0.793 → 0.988/0.814/0.840
    against the full window only, every sim bit-identical). The estimate and P are untouched (as the smoother's
    ``sigma_residual_correlation``): errors correlated over seconds are averaged down as if white, so P is too small
    about as much as the block sums exceed their predicted variance; an R already inflated by the adaptation counts
    (k_B is normalised by S, not by the innovations' own scatter — that variant, the correlation factor over B,
    measured tyrex 0.8/0.6/1.0 but made three indoor sims over-conservative). Measured: tyrex non-running rms(err/σ)
    2.3/1.6/2.9 → 1.4/0.9/1.6 (final errors bit-identical; k_B 1.3–3.7 at w = 0); sims (seeds 0/1) 20 meet, 18
    honest unchanged, pooled rms(err/σ) 0.92/0.96/0.87 → 0.89/0.94/0.86, five indoor runs' rms(err/σ) 1–30 % lower
    (phoning-indoor 1 0.97/0.79/0.65 → 0.68/0.50/0.60), the other printed columns identical; seed 2 unchanged (12 of
    12, 6 honest). Needs ``mag_shrink_window`` > ``sigma_corr_block`` (and ``mag_nis_window`` > 0); diagnostics
    ``sigma_correlation_factor`` gives the factor at the end.
    ``nis_adapt_min`` < 1 lets covariance matching also *shrink* R (the sims' 3-D magnetometer NIS is ~0.3 for
    3 dimensions: R ≈ 10× too large there): measured with 0.1 and a 300-update window, sims 18 → 20 of 24 meet
    the targets and 9 → 16 honest (worst axis after 50 s 0.090 → 0.052 deg/s mean), but the real walks lose
    (all-axis 0.28 → 0.31 deg/s, 6 → 4 of 8 within 0.3), so it stays 1 (an option for a clean field).
    ``mag_shrink_window`` (default **300** accepted magnetometer updates, 0 = off; bench/RESULTS.md "Session 5:
    R that shrinks only where the innovations are white") is the shrink gated by whiteness: a second, long
    window of the same rows gives a lower bound for the magnetometer's α, :func:`filter.model.white_shrink_floor`:
    a = clip(α_cm · c, ``mag_shrink_min`` (0.1), 1) over the long window, raised to the whiteness weight
    w = clip((``mag_shrink_white_max`` (2) − c) / (``mag_shrink_white_max`` − 1), 0, 1) of its correlation factor c
    (block ``nis_corr_block``; ``mag_shrink_white_max`` inf = no gate). The short window still inflates R as
    above (α = clip(α_cm · c over ``mag_nis_window``, that floor, ``nis_adapt_max``)), the floor is 1 until the
    long window is full — or with ``mag_shrink_min_fill`` = k (default **60**; None = the window) once k accepted
    updates are in it (the window so far until it is full), which also starts the whiteness rules
    (``gyro_bias_drive_white``, ``mag_sync_sigma_white_s``, ``mag_average_white``) k updates in: at 10 Hz the
    300-update window needs 30 s, a third of the 100-s indoor convergence target (bench/RESULTS.md Filter
    "Session 7": k = 60 with ``mag_average_white`` takes sims seeds 0/1 to 22 of 24 meet, worst axis after 50 s
    0.047 → 0.029 deg/s mean, seed 2 0.030 → 0.018, but 18 → 15 honest, under-confident; tyrex 8 of 8 with the
    same summary, 4 of 10 bit-identical: a 60-update whiteness is noisy). White innovations (the sims' c
    1.1–1.3) earn the small R, correlated ones (the real walks' c 1.8–2.9) keep R0 as the floor: measured sims
    18 → 20 of 24 meet, 9 → 15 honest (worst axis after 50 s 0.090 → 0.057 deg/s mean), the 8 non-running real
    walks unchanged (6 of 8 within 0.3, all-axis 0.28).

    Hard iron (``mag_hard_iron``): ``'auto'`` subtracts the device's own hard-iron estimate when the recording
    carries it in ``meta.extra`` (``hard_iron_uT`` / ``mag_hard_iron_uT``; the tyrex reader puts the Android
    estimate there), else the one fitted over the log by :func:`imu.detect.fit_field_model` (a calibration
    step, as a phone does); ``'none'`` never subtracts. A constant offset in b does not rotate with the device,
    so a reference captured in n would turn it into a spurious attitude signal (the Nexus 5's ~400 µT raw z
    offset would swamp a 45 µT field): it must go before any magnetometer update.

    ``time_offsets``: ``'estimate'`` removes the magnetometer latency vs the gyro found by
    :func:`imu.detect.estimate_time_offsets` (REAL-DATA-NOTES pitfall 1: ~28 ms on the Nexus 5); ``'none'``.

    Sanity gate: a gyro-bias estimate is evaluated before it is fed back; an update that would put any axis
    beyond ``gate_bias_max`` (rad/s) or move it by more than ``gate_step_sigma`` × its prior sigma is rejected
    (counted in ``gate_rejected``). The zero-rate update is exempt from the step test (it observes the bias
    directly and is what recovers a filter that drifted while walking).

    ``cov_every``: the covariance is propagated every this many gyro samples (and before every update);
    the mechanisation runs at every gyro sample. ``output_hz``: rate of the output Track (flags OR-ed over each
    output interval). ``kernel``: ``'numba'`` (fast path) or ``'python'`` (the readable numpy reference).
    ``gravity``: |g| in m/s² (``nan`` = estimated from the first second's mean specific force).
    """

    gyro_noise: float = 3e-4
    accel_noise: float = 2e-3
    mag_noise_uT: float = 0.5

    gyro_bias_sigma0: float = 5.0 * DEG
    gyro_bias_drive: float = 1e-4
    gyro_bias_tau_s: float = math.inf
    gyro_bias_drive_white: float | None = 5e-5
    accel_bias_sigma0: float = 0.06 * 9.80665
    accel_bias_drive: float = 1e-4
    accel_bias_tau_s: float = math.inf
    gyro_scale_sigma0: float = 0.03
    gyro_scale_drive: float = 1e-6
    gyro_scale_tau_s: float = math.inf
    gyro_scale_gain: float = 1.0
    accel_scale_sigma0: float = 0.02
    accel_scale_drive: float = 1e-6
    accel_scale_tau_s: float = math.inf
    use_gyro_misalignment: bool = True
    gyro_mis_sigma0: float = 0.005
    gyro_mis_drive: float = 1e-6
    gyro_mis_tau_s: float = math.inf

    att_sigma0_rad: float = 3.0 * DEG
    heading_sigma0_rad: float = 10.0 * DEG
    vel_sigma0_m_s: float = 1.0
    pos_sigma0_m: float = 1.0

    use_pseudo_position: bool = True
    pseudo_period_s: float = 1.0
    pseudo_tune_periods: int = 3
    pseudo_sigma_factor: float = 5.0
    pseudo_sigma_min_m: float = 0.05
    pseudo_sigma_max_m: float = 10.0
    pseudo_vel_sigma_m_s: float = 1.5

    use_accel: bool = True
    accel_update_hz: float = 2.0
    accel_t1: float = 0.3
    accel_t2: float = 1.0
    accel_sigma_static: float = 0.5
    accel_sigma_low: float = 2.0
    accel_k: float = 1.0
    accel_max_rate: float = 2.0
    accel_mode: Literal["window", "sample"] = "window"
    accel_window_s: float = 1.0
    accel_window_sigma: float = 0.5
    accel_window_dynamics: bool = True
    accel_sat_vel_noise: float | None = None
    accel_sat_min_fraction: float = 0.05
    accel_sat_window_s: float = 2.0

    use_mag: bool = True
    mag_update_hz: float = 10.0
    mag_capture_samples: int = 5
    mag_sigma_floor_uT: float = 1.0
    mag_sync_sigma_s: float = 0.03
    mag_sync_sigma_white_s: float | None = 0.0075
    mag_average_white: bool = True
    mag_gate_nis: float = 10.83
    mag_mode: Literal["heading", "full", "relative"] = "relative"
    mag_clone_interval_s: float = math.inf
    mag_rel_gate_nis: float = 16.27
    mag_hard_iron_state: bool = True
    mag_hard_iron_sigma0_uT: float = 3.0
    mag_hard_iron_drive: float = 0.01
    mag_lag_state: bool = True
    mag_lag_sigma0_s: float = 0.02
    mag_lag_drive: float = 1e-4
    mag_recapture_after: int = 10
    mag_join_periods: bool = True
    mag_join_gap_s: float = 2.5
    mag_join_tol_uT: float = 3.0
    mag_join_scatter_k: float = 3.0
    mag_join_tol_max_uT: float = 8.0
    mag_join_spread_max_uT: float = 6.0
    mag_join_spread_tau_s: float = 5.0
    mag_hard_iron: Literal["auto", "none"] = "auto"
    time_offsets: Literal["estimate", "none"] = "estimate"

    mag_nis_window: int = 20
    accel_nis_window: int = 20
    nis_adapt_max: float = 100.0
    nis_adapt_min: float = 1.0
    nis_corr_block: int = 5
    mag_shrink_window: int = 300
    mag_shrink_min: float = 0.1
    mag_shrink_white_max: float = 2.0
    sigma_corr_block: int = 20
    mag_shrink_min_fill: int | None = 60
    use_zero_rate: bool = True
    zero_rate_samples: int = 20
    zero_rate_floor: float = 0.05 * DEG

    gate_bias_max: float = 20.0 * DEG
    gate_step_sigma: float = 6.0

    cov_every: int = 8
    output_hz: float = 10.0
    kernel: Literal["numba", "python"] = "numba"
    gravity: float = float("nan")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and f.name != "gravity" and (math.isnan(v) or v < 0):
                raise FilterError(f"FilterParams.{f.name} = {v}: must be a non-negative number")
        if self.accel_mode not in ("window", "sample"):
            raise FilterError(f"FilterParams.accel_mode = {self.accel_mode!r}: use 'window' or 'sample'")
        for name in ("pseudo_period_s", "accel_window_s", "accel_update_hz", "mag_update_hz", "output_hz"):
            if not getattr(self, name) > 0 or math.isinf(getattr(self, name)):
                raise FilterError(f"FilterParams.{name} = {getattr(self, name)}: must be a positive finite number")
        for name in ("cov_every", "mag_capture_samples", "mag_recapture_after", "zero_rate_samples",
                     "pseudo_tune_periods"):
            if int(getattr(self, name)) < 1:
                raise FilterError(f"FilterParams.{name} = {getattr(self, name)}: must be an integer >= 1")
        for name in ("mag_nis_window", "accel_nis_window", "nis_corr_block", "mag_shrink_window",
                     "sigma_corr_block"):
            if int(getattr(self, name)) < 0:
                raise FilterError(f"FilterParams.{name} = {getattr(self, name)}: must be an integer >= 0 (0 = off)")
        if not self.gyro_scale_gain <= 1.0:
            raise FilterError(f"FilterParams.gyro_scale_gain = {self.gyro_scale_gain}: must be in [0, 1]")
        if not self.nis_adapt_max >= 1.0:
            raise FilterError(f"FilterParams.nis_adapt_max = {self.nis_adapt_max}: must be >= 1")
        if not 0.0 < self.mag_shrink_min <= 1.0:
            raise FilterError(f"FilterParams.mag_shrink_min = {self.mag_shrink_min}: must be in (0, 1]")
        if not self.mag_shrink_white_max > 1.0:
            raise FilterError(f"FilterParams.mag_shrink_white_max = {self.mag_shrink_white_max}: must be > 1 "
                              "(a correlation factor; inf = shrink regardless of correlation)")
        if not 0.0 < self.nis_adapt_min <= 1.0:
            raise FilterError(f"FilterParams.nis_adapt_min = {self.nis_adapt_min}: must be in (0, 1]")
        if self.accel_t2 < self.accel_t1:
            raise FilterError(f"FilterParams.accel_t2 = {self.accel_t2} < accel_t1 = {self.accel_t1}")
        if self.pseudo_sigma_max_m < self.pseudo_sigma_min_m:
            raise FilterError("FilterParams.pseudo_sigma_max_m must be >= pseudo_sigma_min_m")
        if self.kernel not in ("numba", "python"):
            raise FilterError(f"FilterParams.kernel = {self.kernel!r}: use 'numba' or 'python'")
        if self.mag_mode not in ("heading", "full", "relative"):
            raise FilterError(f"FilterParams.mag_mode = {self.mag_mode!r}: use 'heading', 'full' or 'relative'")
        if not 0.0 < self.mag_join_spread_tau_s < math.inf:
            raise FilterError(f"FilterParams.mag_join_spread_tau_s = {self.mag_join_spread_tau_s}: must be a positive "
                              "finite number of seconds")
        if not self.mag_clone_interval_s > 0:
            raise FilterError(f"FilterParams.mag_clone_interval_s = {self.mag_clone_interval_s}: must be > 0 s "
                              "(inf = one clone per QSMF period)")
        v = self.accel_sat_vel_noise
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < math.inf):
            raise FilterError(f"FilterParams.accel_sat_vel_noise = {v!r}: must be None (by mag_mode) or a "
                              "non-negative number (m/s/√s)")
        v = self.gyro_bias_drive_white
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < math.inf):
            raise FilterError(f"FilterParams.gyro_bias_drive_white = {v!r}: must be None (off) or a non-negative "
                              "finite drive in rad/s/√s")
        v = self.mag_shrink_min_fill
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise FilterError(f"FilterParams.mag_shrink_min_fill = {v!r}: must be None (the whole "
                              "mag_shrink_window) or a positive whole number of magnetometer updates")
        v = self.mag_sync_sigma_white_s
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v < math.inf):
            raise FilterError(f"FilterParams.mag_sync_sigma_white_s = {v!r}: must be None (off) or a non-negative "
                              "finite time in s")
        if not self.accel_sat_min_fraction <= 1.0:
            raise FilterError(f"FilterParams.accel_sat_min_fraction = {self.accel_sat_min_fraction}: must be in "
                              "[0, 1] (a fraction of the accelerometer samples)")
        if not 0.0 < self.accel_sat_window_s < math.inf:
            raise FilterError(f"FilterParams.accel_sat_window_s = {self.accel_sat_window_s}: must be a positive "
                              "finite number of seconds")
        if self.time_offsets not in ("estimate", "none"):
            raise FilterError(f"FilterParams.time_offsets = {self.time_offsets!r}: use 'estimate' or 'none'")
        if self.mag_hard_iron not in ("auto", "none"):
            raise FilterError(f"FilterParams.mag_hard_iron = {self.mag_hard_iron!r}: use 'auto' or 'none'")
        g = self.gravity
        if not math.isnan(g) and not 9.0 < g < 10.5:
            raise FilterError(f"FilterParams.gravity = {g} m/s^2 is implausible; use nan to estimate it")

    @property
    def sat_vel_noise(self) -> float:
        """The velocity noise under sustained accelerometer clipping (m/s/√s) that applies: ``accel_sat_vel_noise``,
        or when it is None 20 with ``mag_mode='relative'`` and 0 otherwise."""
        if self.accel_sat_vel_noise is not None:
            return float(self.accel_sat_vel_noise)
        return 20.0 if self.mag_mode == "relative" else 0.0


#: The default settings (a module-level instance, usable as a function default).
DEFAULT_PARAMS = FilterParams()
