"""The core: numerics, compiled programs and batching, with no knowledge of the arm.

`_math` (tolerances, `atan2`), `_vec` (struct-of-arrays vectors and rotations, materialisation),
`_stacks` (short stacks along a leading axis), `_spline` (cubic splines), `_program_keys`,
`_programs` and `_program_files` (jitted functions whose compiled programs are kept between
processes: their keys, the calls, the cache folder), `_linear_map` (a linear map as one
primitive of two kept programs), `_batch` (lane alignment, chunks, parts on the cores) and the
public `batching` (`cobot_ik.batching`).
"""
