"""The help texts of the `cobot-ik` command: the robot option, the file formats of `solve`,
`track` and `retime`, their outputs and examples (the epilogs of `cobot-ik COMMAND --help`)."""

ROBOT_HELP = (
    "a preset, paper (default), iiwa7 or iiwa14; a URDF (.urdf, or .xml with a <robot> root) or"
    " MJCF (.xml) file of an SRS arm (see --tip); or a .toml/.json file with the fields of"
    " cobot_ik.Robot: d1, d3, d5, d7 (m, required), q_min, q_max (7 numbers each, rad; default"
    " ±π), sign, offset (7 numbers), base, tool (4x4 lists), qd_max (7 numbers, rad/s),"
    " qdd_max (7 numbers, rad/s²), name"
)

POSE_FORMATS = """\
pose files:
  .npy   an (N, 4, 4) float array of rigid transforms, metres, base frame.
  .csv   a header line, then one pose per line, comma-separated: columns x, y, z (m) and
         either phi, theta, psi (ZYZ Euler angles, rad: R = Rz(phi) Ry(theta) Rz(psi), the
         paper's φ1, φ2, φ3) or qw, qx, qy, qz (a quaternion w + xi + yj + zk, normalised;
         zero is rejected). Names are case-insensitive, in any order; other columns are
         ignored.
"""

SOLVE_EPILOG = (
    POSE_FORMATS
    + """
output (by the extension of OUT):
  .npy   the (N, 7) float64 joint angles (rad), and beside it <name>.status.npy, a structured
         array of N records (ok bool, status int32, swivel float64 rad, branch int32).
  .csv   columns q1..q7 (rad), ok (0/1), status, swivel (rad), branch.
swivel is in (-π, π].
status is the bit set of cobot_ik.Status (UNREACHABLE_FAR 1, UNREACHABLE_NEAR 2,
SHOULDER_SINGULAR 4, ELBOW_SINGULAR 8, WRIST_SINGULAR 16, ELBOW_ON_AXIS 32, OUTSIDE_LIMITS 64,
INVALID_INPUT 128, NO_FEASIBLE_SOLUTION 256); ok = 0 marks a pose not reached inside the limits
(not an error). With --swivel, swivel and branch are the ones given; otherwise the ones found.

objectives (--objective, for the search over swivel angles and branches):
{objectives}

examples:
  cobot-ik solve poses.npy --robot iiwa14 -o q.npy
  cobot-ik solve poses.csv --swivel 0.5 --branch 2 -o q.csv
  cobot-ik solve poses.csv --objective barrier --robot my_arm.toml -o q.csv
  cobot-ik solve poses.npy --seed current.npy -o q.npy       # nearest to (N, 7) seeds
  cobot-ik solve poses.npy --objective any -o q.npy          # any in-limit answer, fastest

Compilation takes a few seconds for --swivel and about half a minute for the search; set
JAX_COMPILATION_CACHE_DIR to a directory to keep compiled programs between runs.
"""
)

TRACK_EPILOG = """\
path files:
  .csv   as the pose files of `cobot-ik solve` (x, y, z and phi, theta, psi or qw, qx, qy, qz)
         with a time column t (s), strictly increasing.
  .npz   arrays t (n,) s, strictly increasing, and T (n, 4, 4) rigid transforms (m).
The n >= 2 samples are interpolated by cobot_ik.SampledPath (C2 splines through every sample).
The path starts at the first sample's time; the output keeps that time base.

output (by the extension of OUT):
  .csv   columns t (s), q1..q7 (rad), position_error (m), rotation_error (rad),
         wrist_error (m), manipulability (m³), speed_ratio, one row per step.
  .npz   the fields of cobot_ik.TrackResult: t (n,), q (n, 7), qd (n, 7), wrist_error,
         position_error, rotation_error, manipulability, damping, speed_ratio (n,).
speed_ratio is the largest |q̇_i| / qd_max_i over the joints (0 without velocity limits);
the summary line gives the worst over the steps and its joint.

The tracker starts from the analytic IK of the first pose at --swivel and --branch.

examples:
  cobot-ik track path.csv --robot iiwa14 -o trajectory.csv
  cobot-ik track path.npz --swivel 1.0 --dt 5e-4 --integrator rk4 -o trajectory.npz
"""


RETIME_EPILOG = """\
joint path files:
  .npz   arrays q (n, 7) rad and, optionally, t (n,) s: the output of `cobot-ik track`.
  .csv   columns q1..q7 (rad) and, optionally, t (s), strictly increasing.
  .npy   one (n, 7) array (rad); its parameter is then uniform on [0, 1].
The n >= 2 samples are joined by the C2 cubic spline through them (not-a-knot ends); the
timing is TOPP-RA's (cobot_ik.retime), from rest to rest.

output (by the extension of OUT):
  .csv   columns t (s), q1..q7 (rad), qd1..qd7 (rad/s), qdd1..qdd7 (rad/s²), one row per
         sample (or per tick with --rate).
  .npz   t, q, qd, qdd and duration; without --rate also s, sd (ds/dt) and sdd (d²s/dt²).

examples:
  cobot-ik track path.npz --robot iiwa14 -o tracked.npz
  cobot-ik retime tracked.npz --robot iiwa14 --qdd-max 4 -o timed.csv
  cobot-ik retime joints.npy --robot iiwa14 --qdd-max 4 --rate 1000 -o timed.npz
"""
