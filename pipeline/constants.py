"""Physical constants, frames and the one quaternion convention of gaitcal.

Frames
------
- *sensor frame*: the IMU's own axes, as its accelerometer and gyroscope report them.
- *earth frame*: right-handed, z up (against gravity); x is the initial walking
  direction where a simulator or a heading alignment defines one, else arbitrary.

Quaternions
-----------
Scalar first, ``q = [w, x, y, z]``, unit norm, and ``q`` is the orientation of the
sensor in the earth frame: it rotates a vector given in sensor coordinates into earth
coordinates, ``v_earth = q * v_sensor * conj(q)``. This is the same rotation as
``scipy.spatial.transform.Rotation.from_quat([x, y, z, w]).apply(v_sensor)`` (scipy is
scalar last); :func:`pipeline.quaternion.to_scipy` converts, and a test checks it.

An accelerometer at rest measures the reaction to gravity: ``+G`` along earth ``+z``
(about ``+1 g`` on the axis that points up).
"""

from __future__ import annotations

#: Standard gravity in m/s^2 (CGPM 1901), used for g <-> m/s^2 conversion.
STANDARD_GRAVITY_M_S2 = 9.80665

#: Gravity in the earth frame used to remove gravity from earth-frame acceleration.
GRAVITY_M_S2 = STANDARD_GRAVITY_M_S2

DEG2RAD = 3.141592653589793 / 180.0

SIDES = ("left", "right")

#: IMU file formats that :func:`pipeline.io.read_imu` reads (detected when not given).
IMU_FORMATS = ("canonical", "ngimu", "ximu", "gaitmap", "xsens", "gaittoolbox")

#: Where an IMU is worn (the manifest's ``mount`` column); the bracelets are on the shanks.
#: The algorithm defaults each mount gets are in :mod:`pipeline.mounts`.
MOUNTS = ("shank", "foot")
DEFAULT_MOUNT = "shank"

#: Nominal sampling rate of the Haptic Bracelets of the seed study.
BRACELET_FS_HZ = 256.0
#: Mocap rate of the seed study (Qualisys Oqus).
MOCAP_FS_HZ = 100.0
