"""The real craft's flight-controller signal chain as a named, validated profile (no MuJoCo).

The paper's real flights (Section IV) were flown by Indiflight, TU Delft's INDI fork of
Betaflight, on a 3-inch quadrotor whose exact configuration is not published.  The closest public
evidence is TU Delft's 3-inch "CineRat" profile and the firmware's own defaults; this module
writes that chain down once, every number with its source, beside a description of the paper's
*simulated* chain (`PAPER_CHAIN`).  The profile is the chain only (sensing, filtering, rates);
the airframe it flies is chosen apart (`mjcsd.parameters.airframes`: the paper's craft, or TU
Delft's 3-inch craft, whose rotors the RPM notches then follow at ~316 Hz at hover).  See
``docs/real-craft-chain.md`` for the chain stage by stage.

Sources (read with the search tools; no code taken):
  [P]  ``tudelft/indiflightSupport`` ``Documentation/Drones/CineRat/MTKS_CineRat_profile.txt``
       (newest stored version, commit 3a07c67, 2024-08-23; the 2024-08-12 version 21b609d had
       ``indi_act_limit = 80``, the newest has 100); the same settings appear in
       ``Documentation/Drones/CineRat/BTFL_cli_backup_20240914_153520_MATEKH743.txt``
       (an Indiflight 5.0.0 CLI diff of the craft, commit 39fbeff).
  [RF] ``tudelft/indiflight`` ``src/main/flight/rpm_filter.c``, ``src/main/pg/rpm_filter.c``,
       ``src/main/flight/rpm_filter.h``; Betaflight's newer ``betaflight/betaflight``
       ``src/main/flight/rpm_filter.c`` adds per-harmonic weights (``rpm_filter_weights``).
  [G]  ``tudelft/indiflight`` ``src/main/sensors/gyro.c``, ``gyro_init.c``,
       ``gyro_filter_impl.c``, ``src/main/fc/core.c``, ``src/main/fc/tasks.c``.
  [I]  ``tudelft/indiflight`` ``src/main/flight/indi_init.c``, ``src/main/flight/indi.c``.
  [B]  ``tudelft/indiflight`` ``src/main/blackbox/blackbox.c``.
  [D]  ``tudelft/indiflight`` ``src/main/drivers/dshot.c``, ``src/main/drivers/accgyro/accgyro.h``.
  [L]  the header of a published Indiflight 5.0.0 STM32H743 blackbox log of TU Delft's:
       ``tudelft/indiflightSupport``
       ``Documentation/Papers/Data/IMAV2024_ExperimentData/LOG00472.BFL`` (commit 44abf26,
       logged 2024-06-12; removed from the repository later).
  [paper] Section IV (1000 Hz log resampled to 500 Hz), IV-A (D = 6, W = 48), III-B (250 Hz,
       D = 3, W = 24).

Where the paper's craft may differ from the CineRat profile (open, documented, not guessed):
- hover speed: CineRat's ``indi_act_hover_rpm = 20000`` (333 Hz) is an INDI configuration value,
  and TU Delft's published logs of this craft hover at ~1950 rad/s (310 Hz; [L] and
  ``IROS2024_ExperimentData/LOG00262.BFL``, see ``docs/real-craft-chain.md``); the paper's
  simulated kappa gives 1104 rad/s (10.5 krpm, 176 Hz).  The RPM notches here are centred on
  the *simulated* rotor speeds: 176 / 351 / 527 Hz at hover on the paper's airframe,
  316 / 632 / 949 Hz on TU Delft's 3-inch airframe (all below the 960 Hz ceiling, 0.48 x 2 kHz).
- log rate: CineRat logs at ``blackbox_sample_rate = 1/4`` of 2 kHz = 500 Hz (the published
  logs: ~505 Hz, intervals 1.95-2.22 ms); the paper says 1000 Hz resampled to 500 Hz, so its
  craft was configured differently (1/2) or "1000 Hz" is loose; how it resampled is not said
  (`resampling`; irregular intervals suggest interpolation onto a regular grid).
- which rotor speed the paper's AC1 used: the blackbox holds ``omega`` (the INDI 15 Hz
  synchronous low-pass of the telemetry) and ``omegaUnfiltered`` (raw telemetry) [B]
  (`logged_rotor_speed`).
- the gyro chip (its internal anti-alias filter, e.g. the ICM-42688P's 258 Hz) and whether the
  IMU is soft-mounted are not published (`soft_mount` is off by default).
- DShot telemetry dropouts: the firmware holds the last valid value [D]; the rate is not
  published (`telemetry_dropout_probability` = 0 by default).
"""

from __future__ import annotations

import dataclasses
import math

RESAMPLE_METHODS = ("decimate", "average", "interpolate")
LOGGED_ROTOR_SPEEDS = ("omega", "omega_unfiltered")
GYRO_LPF_TYPES = ("pt1", "pt2", "pt3", "biquad")
THRUST_FEEDBACKS = ("velocity", "accelerometer")  # mjcsd.control.indi.THRUST_FEEDBACKS (the same; tested)


def _check_positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")


def _check_nonnegative(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


def _check_below_nyquist(name, frequency_hz, rate_hz, where):
    _check_positive(name, frequency_hz)
    if frequency_hz >= 0.5 * rate_hz:
        raise ValueError(f"{name} {frequency_hz!r} Hz must be below the Nyquist frequency "
                         f"{0.5 * rate_hz!r} Hz of the {rate_hz!r} Hz {where}")


@dataclasses.dataclass(frozen=True)
class SoftMount:
    """An IMU on a soft (rubber-grommet or foam) mount: a second-order resonance between frame and gyro.

    Modelled as the base-excitation transmissibility of a mass-spring-damper
    (`mjcsd.maths.filters.soft_mount_resonance`, bilinear transform pre-warped at the natural
    frequency, run at the physics rate).  Ranges to explore (an engineering estimate
    for rubber-grommet or foam mounted flight controllers and gyro boards, not a measurement of
    any craft): natural frequency 80-400 Hz, damping ratio 0.05-0.2.  The
    CineRat's mounting is not published; values outside the typical ranges are accepted (a
    study may sweep them) but must be physical: 0 < damping <= 1, natural frequency below
    the gyro's Nyquist frequency.
    """

    natural_hz: float = 200.0  # f_n [Hz], middle of 80-400 Hz
    damping: float = 0.1  # zeta [-], middle of 0.05-0.2

    TYPICAL_NATURAL_HZ = (80.0, 400.0)
    TYPICAL_DAMPING = (0.05, 0.2)

    def __post_init__(self) -> None:
        _check_positive("soft_mount.natural_hz", self.natural_hz)
        _check_positive("soft_mount.damping", self.damping)
        if self.damping > 1.0:
            raise ValueError(f"soft_mount.damping must be in (0, 1], got {self.damping!r}")


@dataclasses.dataclass(frozen=True)
class Accelerometer:
    """The IMU's accelerometer and Indiflight's accelerometer path; sources in brackets.

    Sources (read with the search tools; no code taken):
      [A]  ``tudelft/indiflight`` ``src/main/sensors/acceleration.c``, ``acceleration_init.c``,
           ``src/main/drivers/accgyro/accgyro_spi_icm426xx.c``, ``gyro_sync.c``,
           ``src/main/fc/tasks.c``, ``src/main/common/filter.c``, ``src/main/blackbox/blackbox.c``,
           ``src/main/flight/indi.c``, ``README.md``; at the commits of the public logs' builds:
           ``ae0775a84`` (the IROS 2024 logs, "Indiflight 5.0.0 (ae0775a84)", March 2024) and
           the newest (September 2024, the CineRat profile's CLI diff), which matches the IMAV
           2024 log's June build (its header says "norevision"; it logs ``accADCafterRpm``,
           added 2024-05-14 in ``6c4605bfe``; ``accUnfiltered`` came back 2024-06-19).
      [L]  the public logs' headers: ``acc_1G:2048``, ``acc_lpf_hz:2500`` (the blackbox prints
           the setting x 100: 25 Hz), ``acc_hardware:0`` (auto-detected chip).
      [DS] the ICM-42605 / ICM-42688-P datasheets (TDK InvenSense): full scale +-2/4/8/16 g,
           16-bit output, noise spectral density 70 ug/sqrt(Hz) in low-noise mode.

    - `rate_hz` 8000 Hz: the firmware's accelerometer rate, ``accSampleRateHz`` for an 8 kHz
      ICM-426xx / MPU6000-class chip (``gyro_sync.c``); the ``ACC`` task is rescheduled at it
      (``tasks.c``) and reads the chip's newest sample (one point sample per task run, no
      averaging).  The March 2024 build (IROS 2024 logs) used 1000 Hz
      (`IROS_2024_ACCELEROMETER`).  It must divide the physics rate.
    - `range_g` 16 g and `counts_per_g` 2048 LSB/g: the driver sets ``INV_FSR_16G`` and
      ``acc_1G = 512 * 4`` (``accgyro_spi_icm426xx.c``); the logs' ``acc_1G:2048`` [L].  The chip's
      16-bit two's-complement output is clipped at -32768 / +32767 counts (+-16 g).
    - `anti_alias_hz` 126 Hz: the chip's accelerometer anti-alias filter as the driver sets it
      (``AAF_CONFIG_126HZ`` since 2024-05-14; 258 Hz in the March build); run at the physics
      rate (the chip's output rate is the gyro's, 8 kHz).  Modelled as a 2nd-order Butterworth
      biquad: the cut-off is the driver's, the order is an assumption (the datasheet's filter is
      not described beyond its bandwidth table).  0 = off.
    - `noise_density_g` 70e-6 g/sqrt(Hz) [DS]: white noise at the chip's output rate, sigma =
      density x sqrt(rate / 2) per sample, before the anti-alias filter.
    - `rpm_filter` False: ``USE_ACCEL_RPM_FILTER`` is a compile-time option the README lists
      commented out under "DANGEROUS modes" [A]; the IMAV 2024 log's ``accADCafterRpm`` still
      carries the rotors' 1P line at the strength of the IROS logs' unfiltered accelerometer
      (docs/real-craft-chain.md), so the craft's build did not filter it.  When True, one notch
      per motor at its 1P frequency (``MIN(harmonics, 1)``), the gyro filter's Q, minimum,
      fade range and ceiling (``MIN(gyro ceiling, 0.48 x rate_hz)``), all four recomputed at
      every accelerometer sample, in cascade: what the code intends.  As written the firmware
      passes a sample period in seconds where ``biquadFilterUpdate`` takes whole microseconds
      (0 after the cast) and feeds every motor's notch the unfiltered sample, so even compiled
      it would not notch; the model does the intended thing so the option means something.
    - `lpf_hz` 25 Hz: ``acc_lpf_hz`` [L] (the default in ``acceleration_init.c``), a PT2
      (``pt2FilterGain``, the cut-off corrected per stage) at `rate_hz`, on the after-RPM value
      truncated to an integer (``const int16_t val``); its output is ``accADCf``, logged as
      ``accSmooth``.  0 = off.
    - `offset_g` (0, 0, 0) g: a constant zero-g offset of the chip's reading (forward-left-up),
      after the mount and before the noise and the anti-alias filter; zero is a calibrated chip (the
      firmware subtracts its calibration trims; a residual offset or an uncalibrated board is not
      zero).  For studying what a biased accelerometer does to INDI's thrust loop.
    """

    rate_hz: float = 8000.0
    range_g: float = 16.0
    counts_per_g: float = 2048.0
    anti_alias_hz: float = 126.0
    noise_density_g: float = 70e-6
    rpm_filter: bool = False
    lpf_hz: float = 25.0
    offset_g: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        _check_positive("accelerometer.rate_hz", self.rate_hz)
        _check_positive("accelerometer.range_g", self.range_g)
        _check_positive("accelerometer.counts_per_g", self.counts_per_g)
        _check_nonnegative("accelerometer.anti_alias_hz", self.anti_alias_hz)
        _check_nonnegative("accelerometer.noise_density_g", self.noise_density_g)
        if not isinstance(self.rpm_filter, bool):
            raise ValueError(f"accelerometer.rpm_filter must be True or False, got {self.rpm_filter!r}")
        if self.lpf_hz != 0:
            _check_below_nyquist("accelerometer.lpf_hz", self.lpf_hz, self.rate_hz, "accelerometer rate")
        offset = self.offset_g
        if not (isinstance(offset, (tuple, list)) and len(offset) == 3
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in offset)):
            raise ValueError(f"accelerometer.offset_g must be three finite numbers (g, forward-left-up), got {offset!r}")
        object.__setattr__(self, "offset_g", tuple(float(v) for v in offset))

    @property
    def max_count(self) -> int:
        """The largest positive reading, counts: range x counts per g - 1 (32767 at +-16 g, 2048/g)."""
        return int(round(self.range_g * self.counts_per_g)) - 1

    @property
    def min_count(self) -> int:
        """The most negative reading, counts (-32768)."""
        return -int(round(self.range_g * self.counts_per_g))


ESTIMATOR_KINDS = ("mocap", "ekf")


@dataclasses.dataclass(frozen=True)
class EstimatorConfig:
    """Where INDI's position and velocity come from; the model is `mjcsd.systems.estimator`.

    - `kind` "mocap" (this project's earlier choice and the default, so existing flights are as
      they were: point samples of the true position and velocity with the paper's noise at every
      INDI step) or "ekf" (the firmware's path: a Kalman filter propagated on the accelerometer's
      low-passed reading at the profile's position rate, corrected by motion capture).
    Sources of the "ekf" numbers (read with the search tools, no code taken):
      [E] ``tudelft/indiflight`` ``src/main/flight/ekf.c`` (``initEkf``, ``runEkf``: Q and R are the
          settings x 1e-4; the update uses the newest message, its delay-compensated variant is
          commented out), ``src/main/io/external_pos.c``, ``src/main/fc/tasks.c`` (``TASK_EKF`` 500 Hz).
      [C] TU Delft's 3-inch CLI diff ``Documentation/Drones/CineRat/BTFL_cli_backup_20240914_153520_MATEKH743.txt``
          (``tudelft/indiflightSupport``, commit 39fbeff): ``ekf_use_attitude_estimate = 1``,
          ``ekf_use_position_estimate = 1``, ``ekf_proc_noise_acc_bias = 20,20,20``,
          ``ekf_meas_noise_position = 5000,5000,40000``.
      [LOGS] the shared public logs (``docs/real-craft-chain.md``): ``extPos`` changes every
          39.7-61.5 ms (median 41.7 ms) in the IROS 2024 logs.
    - `mocap_rate_hz` 25 Hz: the messages' rate as the logs show it [LOGS] (the 39.7 ms floor of
      the intervals; longer ones are messages whose position did not change by the log's 1 mm).
    - `mocap_delay_s` 0 s: the message's age on arrival is not in the logs; 0 is the firmware's own
      assumption (its update ignores the delay [E]); a study may set whole INDI steps.
    - `mocap_sigma_m` 0.5 mm: motion capture's own noise per axis, a stated choice (the logs'
      1 mm resolution bounds it from above).
    - `process_noise_acc` 0.5 (m/s^2)^2: ``ekf_proc_noise_acc`` default 5000 x 1e-4 [E] ([C] keeps it).
    - `process_noise_bias` 0.002 (m/s^2)^2: ``ekf_proc_noise_acc_bias`` 20 x 1e-4 [C].
    - `position_noise` (0.001, 0.001, 0.001) m^2: ``ekf_meas_noise_position`` default 10 x 1e-4 [E].
      Chosen by the logs, not by [C]: replaying the estimator on the eight IROS 2024 logs'
      own ``accSmooth``, ``quat`` and ``extPos`` (`mjcsd.identification.estimator_replay`) gives
      the logged ``pos`` to 15-170 mm RMS per axis with this value, against 30-800 mm with [C]'s
      5000, 5000, 40000 (`CINERAT_2024_ESTIMATOR`, the September 2024 diff, after those flights).
    - `initial_variance` 1: every state's starting variance [E] (``P_diag0``).
    """

    kind: str = "mocap"
    mocap_rate_hz: float = 25.0
    mocap_delay_s: float = 0.0
    mocap_sigma_m: float = 0.0005
    process_noise_acc: float = 0.5
    process_noise_bias: float = 0.002
    position_noise: tuple[float, float, float] = (0.001, 0.001, 0.001)
    initial_variance: float = 1.0

    def __post_init__(self) -> None:
        if not (isinstance(self.kind, str) and self.kind in ESTIMATOR_KINDS):
            raise ValueError(f"estimator.kind must be one of {', '.join(ESTIMATOR_KINDS)}, got {self.kind!r}")
        _check_positive("estimator.mocap_rate_hz", self.mocap_rate_hz)
        _check_nonnegative("estimator.mocap_delay_s", self.mocap_delay_s)
        _check_nonnegative("estimator.mocap_sigma_m", self.mocap_sigma_m)
        _check_nonnegative("estimator.process_noise_acc", self.process_noise_acc)
        _check_nonnegative("estimator.process_noise_bias", self.process_noise_bias)
        _check_positive("estimator.initial_variance", self.initial_variance)
        noise = self.position_noise
        if not (isinstance(noise, (tuple, list)) and len(noise) == 3
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
                        for v in noise)):
            raise ValueError(f"estimator.position_noise must be three positive variances (m^2), got {noise!r}")
        object.__setattr__(self, "position_noise", tuple(float(v) for v in noise))


# TU Delft's 3-inch CLI diff of September 2024 ([C] above): the firmware's estimate with its
# measurement variances 0.5, 0.5, 4.0 m^2 (the logs of the flights before it fit the default better).
CINERAT_2024_ESTIMATOR = EstimatorConfig(kind="ekf", position_noise=(0.5, 0.5, 4.0))


# The March 2024 build of the IROS 2024 logs (commit ae0775a84): the ACC task at 1 kHz, the chip's
# accelerometer anti-alias filter at 258 Hz ("for 1kHz sample rate"), no accelerometer RPM filter.
IROS_2024_ACCELEROMETER = Accelerometer(rate_hz=1000.0, anti_alias_hz=258.0)


@dataclasses.dataclass(frozen=True)
class IndiflightProfile:
    """Indiflight's signal chain on a 3-inch quadrotor ("indiflight-3inch"); sources in brackets.

    Rates
    - `gyro_rate_hz` 8000 Hz: gyro sampled at 8 kHz (``gyroSetSampleRate`` in
      ``src/main/drivers/accgyro/gyro_sync.c``: 8 kHz for the MPU6000 / ICM-426xx class of
      chips a MATEKH743 carries (BMI270: 3.2 kHz); read in ``taskGyroSample`` [G]).  [L]
      confirms: ``looptime:125``, ``pid_process_denom:4``, ``P interval:4`` (log at 500 Hz),
      ``gyro_lpf1_type:0`` (PT1) at 100 Hz, ``gyro_lpf2_static_hz:0``, ``dyn_notch_count:0``,
      RPM filter 3 / 500 / 60 / 50 / 150, ``motor_poles:12``, ``dshot_bidir:1``,
      ``motor_output_limit:100``.
    - `pid_process_denom` 4: filtering and INDI run every 4th gyro sample, 2 kHz ([P]
      ``pid_process_denom = 4``; [G] ``gyroFilterReady`` / ``gyro.targetLooptime``).  The gyro
      low-pass, the RPM notches and the telemetry low-pass all run at this 2 kHz rate on the
      *mean* of the 4 gyro samples (``gyro_lpf2_static_hz = 0`` [P], so the downsampling is the
      plain average in ``gyroUpdate`` [G]), not at 8 kHz.  The inner loop starts
      `pid_process_denom` / 2 gyro samples (250 us) after the filter task ([G] ``innerLoopReady``).
    - `attitude_rate_denom` 4: the attitude loop runs every 4th INDI step, 500 Hz ([I]
      ``attRateDenom = 4``, not settable from the CLI).
    - `position_rate_hz` 500 Hz: ``TASK_POS_CTL`` ([G] ``tasks.c``); the EKF also 500 Hz.

    Gyro
    - `gyro_range_dps` 2000 deg/s: full scale (``GYRO_SCALE_2000DPS``, 16.4 LSB per deg/s [D]).
    - `gyro_lpf1_type` "pt1", `gyro_lpf1_hz` 100 Hz ([P] ``gyro_lpf1_static_hz = 100``,
      ``gyro_lpf1_dyn_min_hz = 0`` so static; type default PT1 [G] ``gyro.c``).  0 = off.
    - `soft_mount` None: no soft mount by default (not published); `SoftMount` to add one.

    RPM filter ([RF]; [P] sets only ``rpm_filter_min_hz = 60``, the rest are defaults)
    - `rpm_filter_harmonics` 3, `rpm_filter_q` 5.0 (``rpm_filter_q = 500`` / 100),
      `rpm_filter_min_hz` 60 Hz, `rpm_filter_fade_range_hz` 50 Hz, `rpm_filter_lpf_hz` 150 Hz
      (PT1 on the telemetry motor frequency, at the filter rate).  Notch centres are clamped to
      [min Hz, 0.48 x filter rate]; a notch's weight fades linearly from 0 at min Hz to 1 at
      min Hz + fade; 4 motors x harmonics notches per axis, the same on all three axes;
      ``ceil(notches / (1 ms x filter rate))`` notches are recomputed per filter iteration, in
      round-robin order (``RPM_FILTER_DURATION_S`` = 1 ms).
    - `rpm_filter_weights` (1, 1, 1): Betaflight 4.5's per-harmonic weights (``100,100,100``
      default); Indiflight's fork has none, which equals all ones.

    INDI ([I]; [P] indiprofile 0)
    - `indi_sync_lowpass_hz` 15 Hz: 2nd-order Butterworth biquad (``biquadFilterInitLPF``) at
      the INDI rate, applied to the gyro *derivative* (from the gyro after the RPM filter, before
      the gyro low-pass: ``gyroADCafterRpm``), the accelerometer, the actuator-state estimate and
      the telemetry rotor speeds (``omega_fs``); the rate *error* uses the fully filtered gyro
      (``gyroADCf``).
    - `indi_use_rpm_dot_feedback` True: rotor acceleration is the backward difference of the
      filtered telemetry at the INDI rate.
    - `motor_time_constant_s` 0.025 s (``indi_act_time_constant_ms = 25``), used by INDI's
      actuator model (a PT1 on the command).
    - `indi_output_limit` 1.0 (``indi_act_limit = 100`` %, bounded by Betaflight's
      ``motor_output_limit`` default 100 %): the upper bound on INDI's normalised force command.
    - `indi_act_hover_rpm` 20000, `indi_act_max_rpm` 40000, `indi_act_nonlinearity` 0.5,
      `indi_wls_axis_weights` (1, 1, 50, 50, 50, 5) for fx, fy, fz, roll, pitch, yaw.
    - `thrust_feedback` "velocity" | "accelerometer": where INDI's thrust increment takes the
      measured specific force from.  The firmware uses the accelerometer ([I] ``indi.c``
      ``getMotorCommands``: ``spf = accADCafterRpm * acc_1G_rec * GRAVITYf``, through the
      synchronous low-pass, ``dv[2] = spfSpBody.z - spf_fs.z``); "accelerometer" does that with the
      simulated `accelerometer` (its ``accADCafterRpm``, newest reading at each INDI step, through the
      same 15 Hz sync low-pass as the rotor speeds).  The default "velocity" keeps this project's
      earlier choice (the filtered derivative of the noisy velocity), so existing flights are as
      they were: a modelling choice, not the firmware's.

    DShot telemetry ([P] ``dshot_bidir = ON``, ``motor_pwm_protocol = DSHOT600``; [D])
    - `motor_poles` 12 -> 6 pole pairs ([P]; Betaflight's default is 14).  The ESC reports the
      electrical period (9-bit mantissa, 3-bit exponent, the model of
      `mjcsd.parameters.quadrotor.EscTelemetry`); the firmware turns it into
      eRPM / 100 with integer rounding, (600000 + p/2) / p ([D] ``dshot.c``); an invalid frame
      leaves the last value in place (held).  One reply per motor frame, i.e. at the INDI rate.
    - `telemetry_period_jitter_us` 0.5 us (the existing model's choice, not measured).
    - `telemetry_dropout_probability` 0.0 (not published; a chosen rate may be set).

    Log and indicator
    - `log_rate_hz` 1000 Hz, `resample_rate_hz` 500 Hz ([paper] Section IV), `resampling`
      "decimate" | "average" | "interpolate" (not said in the paper; the blackbox itself logs
      plain point samples every N-th loop [B]).
    - `logged_rotor_speed` "omega" (the blackbox field named omega: the INDI-filtered telemetry)
      or "omega_unfiltered"; both are rounded to whole rad/s in the log [B] (`log_round_rad_s`).
    - `ac1_detrend_window` 6, `ac1_window` 48 ([paper] Section IV-A, F_m ~ 20 Hz at 500 Hz).

    Estimate and command path
    - `estimator` `EstimatorConfig()`: where INDI's position and velocity come from: "mocap" (the
      default, this project's earlier choice: noisy point samples at the INDI rate) or "ekf" (the
      firmware's Kalman filter on the accelerometer's ``accSmooth`` at `position_rate_hz`,
      corrected by motion capture at 25 Hz; `mjcsd.systems.estimator`).
    - `esc_command_path` False: True sends INDI's rotor-speed commands through the firmware's
      motor command, a DShot value in ``motorOutput`` [158, 2047] and the ESC's curve
      (`mjcsd.systems.esc`; needs an airframe with idle and top speeds and k_ESC).

    Accelerometer
    - `accelerometer` `Accelerometer()`: the chip and the firmware's accelerometer path (its
      numbers and sources there), behind the same soft mount as the gyro; written to the log
      (``accUnfiltered``, ``accADCafterRpm``, ``accSmooth``) and, with `thrust_feedback`
      "accelerometer", fed to INDI as the firmware does (``accADCafterRpm`` [I]).
    """

    name: str = "indiflight-3inch"
    # rates
    gyro_rate_hz: float = 8000.0
    pid_process_denom: int = 4
    attitude_rate_denom: int = 4
    position_rate_hz: float = 500.0
    # gyro
    gyro_range_dps: float = 2000.0
    gyro_lpf1_type: str = "pt1"
    gyro_lpf1_hz: float = 100.0
    soft_mount: SoftMount | None = None
    # RPM filter
    rpm_filter_harmonics: int = 3
    rpm_filter_q: float = 5.0
    rpm_filter_min_hz: float = 60.0
    rpm_filter_fade_range_hz: float = 50.0
    rpm_filter_lpf_hz: float = 150.0
    rpm_filter_weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    # INDI
    indi_sync_lowpass_hz: float = 15.0
    indi_use_rpm_dot_feedback: bool = True
    motor_time_constant_s: float = 0.025
    indi_output_limit: float = 1.0
    indi_act_hover_rpm: float = 20000.0
    indi_act_max_rpm: float = 40000.0
    indi_act_nonlinearity: float = 0.5
    indi_wls_axis_weights: tuple[float, ...] = (1.0, 1.0, 50.0, 50.0, 50.0, 5.0)
    thrust_feedback: str = "velocity"
    # DShot telemetry
    motor_poles: int = 12
    telemetry_period_jitter_us: float = 0.5
    telemetry_quantise: bool = True
    telemetry_dropout_probability: float = 0.0
    # log and indicator
    log_rate_hz: float = 1000.0
    resample_rate_hz: float = 500.0
    resampling: str = "decimate"
    logged_rotor_speed: str = "omega"
    log_round_rad_s: bool = True
    ac1_detrend_window: int = 6
    ac1_window: int = 48
    # accelerometer (logged; INDI reads it with thrust_feedback "accelerometer")
    accelerometer: Accelerometer = Accelerometer()
    # where INDI's position and velocity come from
    estimator: EstimatorConfig = EstimatorConfig()
    # the ESC command path (DShot values, the ESC's curve) between INDI and the rotors
    esc_command_path: bool = False

    RPM_FILTER_MAX_FRACTION = 0.48  # notch centres kept below 0.48 x filter rate [RF]
    RPM_FILTER_DURATION_S = 0.001  # all notches recomputed within 1 ms [RF] rpm_filter.h
    ERPM_PER_LSB = 100.0  # telemetry unit: 100 eRPM [RF] rpm_filter.h

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name or self.name == "paper":
            raise ValueError(f"name must be a non-empty string other than 'paper', got {self.name!r}")
        _check_positive("gyro_rate_hz", self.gyro_rate_hz)
        _check_positive_int("pid_process_denom", self.pid_process_denom)
        _check_positive_int("attitude_rate_denom", self.attitude_rate_denom)
        _check_positive("position_rate_hz", self.position_rate_hz)
        if self.position_rate_hz > self.indi_rate_hz:
            raise ValueError(f"position_rate_hz {self.position_rate_hz!r} must not exceed the INDI rate {self.indi_rate_hz!r} Hz")
        _check_positive("gyro_range_dps", self.gyro_range_dps)
        if self.gyro_lpf1_type not in GYRO_LPF_TYPES:
            raise ValueError(f"unknown gyro_lpf1_type {self.gyro_lpf1_type!r}; known: {', '.join(GYRO_LPF_TYPES)}")
        if self.gyro_lpf1_hz != 0:
            _check_below_nyquist("gyro_lpf1_hz", self.gyro_lpf1_hz, self.filter_rate_hz, "filter rate")
        if self.soft_mount is not None:
            if not isinstance(self.soft_mount, SoftMount):
                raise ValueError(f"soft_mount must be a SoftMount or None, got {self.soft_mount!r}")
            _check_below_nyquist("soft_mount.natural_hz", self.soft_mount.natural_hz, self.gyro_rate_hz, "gyro rate")
        if isinstance(self.rpm_filter_harmonics, bool) or self.rpm_filter_harmonics not in (0, 1, 2, 3):
            raise ValueError(f"rpm_filter_harmonics must be 0, 1, 2 or 3, got {self.rpm_filter_harmonics!r}")
        if not (isinstance(self.rpm_filter_q, (int, float)) and math.isfinite(self.rpm_filter_q) and self.rpm_filter_q > 0):
            raise ValueError(f"rpm_filter_q must be > 0, got {self.rpm_filter_q!r}")
        _check_below_nyquist("rpm_filter_min_hz", self.rpm_filter_min_hz, self.filter_rate_hz, "filter rate")
        if self.rpm_filter_min_hz >= self.rpm_filter_max_hz:
            raise ValueError(f"rpm_filter_min_hz {self.rpm_filter_min_hz!r} must be below the notch ceiling "
                             f"{self.rpm_filter_max_hz!r} Hz (0.48 x the filter rate)")
        _check_nonnegative("rpm_filter_fade_range_hz", self.rpm_filter_fade_range_hz)
        _check_below_nyquist("rpm_filter_lpf_hz", self.rpm_filter_lpf_hz, self.filter_rate_hz, "filter rate")
        weights = tuple(self.rpm_filter_weights)
        if len(weights) != 3 or not all(isinstance(w, (int, float)) and 0.0 <= w <= 1.0 for w in weights):
            raise ValueError(f"rpm_filter_weights must be three numbers in [0, 1], got {self.rpm_filter_weights!r}")
        _check_below_nyquist("indi_sync_lowpass_hz", self.indi_sync_lowpass_hz, self.indi_rate_hz, "INDI rate")
        _check_positive("motor_time_constant_s", self.motor_time_constant_s)
        if not (isinstance(self.indi_output_limit, (int, float)) and 0.0 < self.indi_output_limit <= 1.0):
            raise ValueError(f"indi_output_limit must be in (0, 1], got {self.indi_output_limit!r}")
        _check_positive("indi_act_hover_rpm", self.indi_act_hover_rpm)
        _check_positive("indi_act_max_rpm", self.indi_act_max_rpm)
        if not (isinstance(self.indi_act_nonlinearity, (int, float)) and 0.0 <= self.indi_act_nonlinearity <= 1.0):
            raise ValueError(f"indi_act_nonlinearity must be in [0, 1], got {self.indi_act_nonlinearity!r}")
        if len(self.indi_wls_axis_weights) != 6 or any(not (w > 0) for w in self.indi_wls_axis_weights):
            raise ValueError(f"indi_wls_axis_weights must be six positive numbers, got {self.indi_wls_axis_weights!r}")
        if not (isinstance(self.thrust_feedback, str) and self.thrust_feedback in THRUST_FEEDBACKS):
            raise ValueError(f"thrust_feedback must be one of {', '.join(THRUST_FEEDBACKS)}, "
                             f"got {self.thrust_feedback!r}")
        _check_positive_int("motor_poles", self.motor_poles)
        if self.motor_poles % 2:
            raise ValueError(f"motor_poles must be even (pole pairs), got {self.motor_poles!r}")
        _check_nonnegative("telemetry_period_jitter_us", self.telemetry_period_jitter_us)
        if not (isinstance(self.telemetry_dropout_probability, (int, float))
                and 0.0 <= self.telemetry_dropout_probability < 1.0):
            raise ValueError(f"telemetry_dropout_probability must be in [0, 1), got {self.telemetry_dropout_probability!r}")
        _check_positive("log_rate_hz", self.log_rate_hz)
        _check_positive("resample_rate_hz", self.resample_rate_hz)
        ratio = self.indi_rate_hz / self.log_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"log_rate_hz {self.log_rate_hz!r} must be the INDI rate {self.indi_rate_hz!r} Hz "
                             f"divided by a whole number (the blackbox logs every N-th loop)")
        if self.resampling not in RESAMPLE_METHODS:
            raise ValueError(f"unknown resampling {self.resampling!r}; known: {', '.join(RESAMPLE_METHODS)}")
        if self.resample_rate_hz > self.log_rate_hz:
            raise ValueError(f"resample_rate_hz {self.resample_rate_hz!r} must not exceed log_rate_hz {self.log_rate_hz!r}")
        if self.resampling != "interpolate":
            step = self.log_rate_hz / self.resample_rate_hz
            if abs(step - round(step)) > 1e-9:
                raise ValueError(f"resampling {self.resampling!r} needs log_rate_hz / resample_rate_hz "
                                 f"to be a whole number, got {step!r}")
        if self.logged_rotor_speed not in LOGGED_ROTOR_SPEEDS:
            raise ValueError(f"unknown logged_rotor_speed {self.logged_rotor_speed!r}; "
                             f"known: {', '.join(LOGGED_ROTOR_SPEEDS)}")
        _check_positive_int("ac1_detrend_window", self.ac1_detrend_window)
        _check_positive_int("ac1_window", self.ac1_window)
        self._check_paths()

    def _check_paths(self) -> None:
        """The accelerometer, the estimator and the ESC path (`__post_init__`'s last checks)."""
        if not isinstance(self.accelerometer, Accelerometer):
            raise ValueError(f"accelerometer must be an Accelerometer, got {self.accelerometer!r}")
        if not isinstance(self.estimator, EstimatorConfig):
            raise ValueError(f"estimator must be an EstimatorConfig, got {self.estimator!r}")
        if self.estimator.kind != "mocap":
            steps = self.indi_rate_hz / self.estimator.mocap_rate_hz
            if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
                raise ValueError(f"estimator.mocap_rate_hz {self.estimator.mocap_rate_hz!r} must divide the INDI rate "
                                 f"{self.indi_rate_hz!r} Hz into whole steps")
            steps = self.indi_rate_hz / self.position_rate_hz
            if abs(steps - round(steps)) > 1e-9:
                raise ValueError(f"position_rate_hz {self.position_rate_hz!r} must divide the INDI rate "
                                 f"{self.indi_rate_hz!r} Hz into whole steps for the estimator")
        if not isinstance(self.esc_command_path, bool):
            raise ValueError(f"esc_command_path must be True or False, got {self.esc_command_path!r}")

    # ---- derived rates [Hz]
    @property
    def indi_rate_hz(self) -> float:
        """INDI inner-loop rate = gyro rate / pid_process_denom (2 kHz)."""
        return self.gyro_rate_hz / self.pid_process_denom

    @property
    def filter_rate_hz(self) -> float:
        """Rate of the gyro low-pass, RPM notches and telemetry low-pass: the INDI rate [G]."""
        return self.indi_rate_hz

    @property
    def attitude_rate_hz(self) -> float:
        """Attitude-loop rate = INDI rate / attitude_rate_denom (500 Hz)."""
        return self.indi_rate_hz / self.attitude_rate_denom

    @property
    def rpm_filter_max_hz(self) -> float:
        """Highest notch centre, 0.48 x the filter rate (960 Hz at 2 kHz) [RF]."""
        return self.RPM_FILTER_MAX_FRACTION * self.filter_rate_hz

    @property
    def pole_pairs(self) -> int:
        return self.motor_poles // 2

    @property
    def gyro_range_rad_s(self) -> float:
        """The gyro's full scale in rad/s (34.9 rad/s for 2000 deg/s)."""
        return math.radians(self.gyro_range_dps)

    @property
    def notch_updates_per_iteration(self) -> int:
        """Notches recomputed per filter iteration: ceil(4 x harmonics / (1 ms x filter rate)) [RF]."""
        if self.rpm_filter_harmonics == 0:
            return 0
        iterations = self.RPM_FILTER_DURATION_S * self.filter_rate_hz
        return max(1, math.ceil(4 * self.rpm_filter_harmonics / iterations - 1e-9))

    def describe(self) -> dict:
        """The profile as plain data (for records and reports)."""
        data = dataclasses.asdict(self)
        data.update(indi_rate_hz=self.indi_rate_hz, attitude_rate_hz=self.attitude_rate_hz,
                    filter_rate_hz=self.filter_rate_hz, rpm_filter_max_hz=self.rpm_filter_max_hz,
                    pole_pairs=self.pole_pairs)
        return data


@dataclasses.dataclass(frozen=True)
class PaperChain:
    """The paper's *simulated* chain (Section III-B-2 / III-B-3), for comparison: not a firmware.

    The controller and the simulation both run at 250 Hz; the state is point-sampled at that
    rate with white noise added (attitude 0.01 rad, velocity 0.01 m/s, body rates 0.009 rad/s);
    no gyro filtering, notches or telemetry model; the monitored rotor speeds are the 250 Hz
    samples; AC1 with D = 3 (F_m ~ 20 Hz) and W = 24.
    """

    name: str = "paper"
    control_rate_hz: float = 250.0  # [Hz], Section III-B-2
    sampling: str = "point"  # the state sampled at the control instants
    noise_attitude_rad: float = 0.01  # sigma_att [rad]
    noise_velocity_m_s: float = 0.01  # sigma_vel [m/s]
    noise_rate_rad_s: float = 0.009  # sigma_rate [rad/s]
    log_rate_hz: float = 250.0  # the rotor speeds used for the indicators [Hz]
    ac1_detrend_window: int = 3  # D, Section III-B-3
    ac1_window: int = 24  # W = 8 D


PAPER_CHAIN = PaperChain()
PROFILE_NAMES = ("indiflight-3inch", "paper")


def profile(name: str) -> IndiflightProfile | PaperChain:
    """The chain named `name`: "indiflight-3inch" (the real craft's) or "paper" (the simulation's)."""
    if name == "indiflight-3inch":
        return IndiflightProfile()
    if name == "paper":
        return PAPER_CHAIN
    raise ValueError(f"unknown profile name {name!r}; known: {', '.join(PROFILE_NAMES)}")
