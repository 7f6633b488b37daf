"""Robot description files, in NumPy: a URDF or MJCF file's chain of revolute joints, the exact
SRS test and the nearest SRS arm, and a `Robot` written as such a file.

`_chain` (a file's chain and its FK by the product of exponentials), `_srs_fit` (the SRS test
and fit), `_urdf` and `_mjcf` (the files read and written) and `descriptions` (`read_urdf`,
`read_mjcf`, `to_urdf`, `to_mjcf`; public as `cobot_ik.descriptions`).
"""
