"""A bracelet-pair gait simulator with motion-capture ground truth.

What it makes
-------------
Straight walks of a wearer with an IMU on each shank (as in the seed, Visi et al. 2017)
or on each foot's instep, recorded by a device model into the canonical IMU format, with
a four-marker plate around each IMU filmed at 100 Hz over the middle of the walkway, and
a truth file. Every signal comes from ONE trajectory per leg: the accelerometer reads
``R^T (d2p/dt2 + g e_z)`` and the gyroscope ``vee(R^T dR/dt)`` of the same position
``p(t)`` and orientation ``R(t)`` that the markers are placed from, all closed-form with
exact derivatives (:mod:`pipeline.sim.kinematics`). With noise and device errors off, the
accelerometer integrated twice (trapezoid rule at 256 Hz, true orientation, gravity
removed) reproduces the sensor path within 1 mm over a whole trial and the gyroscope
reproduces the orientation within 0.1 deg (``tests/test_sim_truth.py``).

API
---
- :func:`simulate_study` ``(preset="paper"|"cohort", *, seed, n_subjects=None, mount,
  device_errors, noise, n_trials, walk_length_m, floor, heel_strike_scale,
  capture_length_m, timestamps, stream_defects) -> SimStudy`` (``.study``: a
  :class:`~pipeline.types.Study`; ``.truth``: :class:`StudyTruth`; ``.trials``);
- :func:`simulate_trial` ``(subject, devices, config, rng) -> SimTrial`` (``.trial``:
  a :class:`~pipeline.types.Trial`; ``.truth``: :class:`TrialTruth`, whose legs'
  :meth:`LegTruth.state` give the true position, velocity, orientation, angular rate and
  specific force at any time);
- :func:`write_sim_study` ``(sim, out_dir, *, mocap_format="csv"|"tsv"|"c3d",
  force=False) -> Path`` and :func:`read_truth` ``(path) -> StudyTruth``;
- parameters: :class:`GaitParams` (per leg), :class:`SubjectParams`,
  :class:`DeviceParams` (per IMU; :meth:`DeviceParams.perfect`), :class:`TrialConfig`;
- the command line: ``gaitcal simulate`` (:mod:`calib.commands.simulate`).

Times in the truth are true seconds from each IMU's first sample; the device samples at
``fs_effective_hz`` (sample ``k`` at ``k / fs_effective_hz``) while its file and the
manifest claim the nominal 256 Hz. The mocap clock runs in true seconds; the IMU's first
sample is at mocap time ``mocap_offset_s`` (per trial, in the manifest).

The walk
--------
Earth frame x along the walk, y left, z up. Both feet stand level at x = 0 for 1.5-3 s
(perfectly still), the leading leg steps first with a short step (0.6 of a step), every
step is drawn around the leg's step length and the steps are scaled together so that both
feet end level at exactly ``walk_length_m`` (the last full step 0.75 of normal, then the
trailing foot is brought level); 1.5-3 s of standing end the trial
(:mod:`pipeline.sim.gait`).

Each leg: in stance the foot rolls over the heel (heel rocker), lies flat, and rolls over
the metatarsal heads (toe rocker) about contact points that do not slide; the shank rolls
forward over the planted foot throughout stance, quick after contact, slower in
mid-stance, fastest before toe off; in every walking stance both segments also roll
sideways by the leg's ``stance_roll_deg`` (the foot everts, the shank sways over it),
fastest in mid-stance. Neither sensor is ever still in a walking stance: the healthy
shank's slowest rate in detected stance is about 30 deg/s (real shanks 27-33), the
foot's a few deg/s while its ankle stays planted. A plain zero-velocity update on the
shank therefore under-reads (the sensor moves at several cm/s where it is taken to be
still). In swing the shank's rate turns smoothly to a
forward peak at mid-swing (set by the swing range, i.e. by knee flexion) and back; the
foot plantar-flexes to about -60 deg after toe off and dorsiflexes to about +24 deg
before contact; the ankle rises (peak height early), clears the floor by the toe
clearance, circumducts outward and moves forward with a smooth speed profile. At initial
contact the heel arrives with a residual velocity that the floor stops within 48 ms
(hard) or 96 ms (soft), and the strap and soft tissue ring at 22 or 11 Hz; heavier heel
strikes are faster contacts. Every profile is built from explicit pieces that meet with
four continuous derivatives (:mod:`pipeline.sim._design`), sampled into C4 curves
(:mod:`pipeline.sim._curves`, which says why that smoothness matters: integrability at
the IMU's rate); the impact is C7 at contact.

Magnitudes and their sources
----------------------------
"Assumed" marks a value chosen to be plausible where no source at hand states it.

=============================================  ===================================  ==========================================
quantity                                       value (healthy / hemiparetic)         source
=============================================  ===================================  ==========================================
stride length, comfortable speed               1.32 m / 0.95 m (0.8-1.1 m cohort)    Oberg et al. 1993 (J Rehabil Res Dev 30:210);
                                                                                     Patterson et al. 2008 (Arch Phys Med
                                                                                     Rehabil 89:304)
stride time                                    1.05 s / 1.45 s                       idem (cadence about 115 / 83 steps/min)
stance fraction                                60 % / 62 % paretic, 70 % non-par.    Perry & Burnfield 2010 (Gait Analysis, 2nd
                                                                                     ed.); Olney & Richards 1996 (Gait Posture
                                                                                     4:136)
foot flat, heel off (fraction of stride)       14 %, 35 %                            Perry & Burnfield 2010 (loading response to
                                                                                     12 %, heel rise from about 31 %)
step-length ratio paretic/non-paretic          1.11                                  Patterson et al. 2008 (ratios about 1.0-1.2)
stride-time variability (SD)                   2 % / 4 % of stride time              Hausdorff 2005 (J NeuroEng Rehabil 2:19);
                                                                                     Balasubramanian et al. 2009 (Gait Posture
                                                                                     29:408)
shank swing range                              75 deg / 45 paretic, 60 non-paretic   assumed; gives peak swing rates of about
                                                                                     460 / 225 / 360 deg/s (real healthy shanks
                                                                                     in shared/data: 460-508 deg/s)
foot pitch: swing maximum / range              +24 / 86 deg (paretic 10 / 45)        assumed, of the order of foot-worn IMU
                                                                                     reports (Mariani et al. 2010, J Biomech
                                                                                     43:2999)
minimum toe clearance                          1.5 cm / 1.0 cm paretic               Winter 1992 (Phys Ther 72:45): 1.3 +- 0.6 cm
circumduction (outward ankle excursion)        1 cm / 6 cm paretic                   assumed
heel speed at contact                          0.45 m/s / 0.25 paretic, 0.40 non-p.  assumed (order of heel contact velocities
                                                                                     in slip research, e.g. Lockhart et al. 2003)
floor stopping time / strap ringing            48 ms, 22 Hz hard; 96 ms, 11 Hz soft  assumed; gives shank impact peaks of 2-4 g
                                                                                     (tibial peak accelerations in walking of a
                                                                                     few g, Lafortune 1991, J Biomech 24:877)
lateral offset of the foot line                +-5 cm / +-9 cm                       assumed (step width about 10 and 18 cm)
effective sample rate                          crystal +-50 ppm; cheap up to +-0.5 % issue 2; the real x-io NGIMU in shared/data:
                                                                                     2.511 ms vs 2.500 ms (0.44 % slow)
accelerometer / gyroscope scale                +-3 %                                 InvenSense MPU-9250 product specification
                                                                                     PS-MPU-9250A-01 rev 1.1 (sensitivity
                                                                                     tolerance +-3 %)
accelerometer bias                             +-60 mg (x, y), +-80 mg (z)           MPU-9250 spec: zero-g initial tolerance
gyroscope bias                                 +-3 deg/s drawn (spec +-5 deg/s)      MPU-9250 spec: initial ZRO tolerance
accelerometer white noise                      300 ug/sqrt(Hz)                       MPU-9250 spec: noise power spectral density
gyroscope white noise                          0.01 deg/s/sqrt(Hz)                   MPU-9250 spec: rate noise spectral density
bias random walk                               1e-4 m/s^2/sqrt(s), 2e-5 rad/s/sqrt(s) assumed (not in the datasheet)
quantisation                                   16 bit over +-16 g, +-2000 deg/s      MPU-9250 spec (2048 LSB/g, 16.4 LSB/(deg/s))
clipping                                       +-16 g, +-2000 deg/s                  the seed's ranges
mounting misalignment                          SD 2 deg per axis (cohort)            assumed
host time stamps                               4 ms latency + U(0, 2 ms) jitter      assumed (wireless link to a laptop)
lost / duplicated samples (option)             2e-4 / 5e-4 per sample                assumed (the real NGIMU file has both)
marker noise                                   0.4 mm SD per coordinate              assumed (optical systems' static jitter of
                                                                                     a few tenths of a mm)
capture volume                                 middle 5 m of the walkway, 2 m wide   issue 2 ("about the middle 5 m")
=============================================  ===================================  ==========================================

Strides inside the capture volume: with a 5 m volume a leg whose strides are L long
fits about ``5 / L - 1`` whole strides per pass; for the paper preset's six trials that
is about 12 (5 / 1.32 - 1) = 33 for the healthy subject and 12 (5 / 0.95 - 1) = 51 for the
stroke survivor (seeds 0-4 give 31-33 and 49-52). The seed reports 42 and 49: its stroke
count is what the geometry gives, its healthy count would need 1.11 m strides (or a
volume about 5.9 m long, which would then give the survivor about 66). The preset keeps
literature stride lengths and lets the counts follow; ``tests/test_sim_realism.py``
states the tolerances.

Speed: about 80 ms of one core per trial (a 200-subject, six-trial cohort takes about
1.5 minutes on one core; ``simulate_study(workers=N)`` spreads subjects over processes
with identical results).

Realism against the real recordings: :mod:`pipeline.sim.realism` and
``experiments/realism.py``.

Not simulated: closed-loop or curved walks (``TrialConfig.loop`` must be False), turns,
magnetometers, temperature drift, cross-axis sensitivity, marker occlusion other than the
capture volume's edges.
"""

from __future__ import annotations

from .files import read_truth as read_truth
from .files import write_sim_study as write_sim_study
from .params import BodyGeometry as BodyGeometry
from .params import DeviceParams as DeviceParams
from .params import GaitParams as GaitParams
from .params import SubjectParams as SubjectParams
from .params import TrialConfig as TrialConfig
from .study import SimStudy as SimStudy
from .study import StudyTruth as StudyTruth
from .study import simulate_study as simulate_study
from .trial import LegTruth as LegTruth
from .trial import SimTrial as SimTrial
from .trial import TrialTruth as TrialTruth
from .trial import simulate_trial as simulate_trial

__all__ = [
    "BodyGeometry",
    "DeviceParams",
    "GaitParams",
    "LegTruth",
    "SimStudy",
    "SimTrial",
    "StudyTruth",
    "SubjectParams",
    "TrialConfig",
    "TrialTruth",
    "read_truth",
    "simulate_study",
    "simulate_trial",
    "write_sim_study",
]
