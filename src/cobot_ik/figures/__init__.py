"""Figures and the view: matplotlib figures of configurations, time histories, swivel
objectives and retimed paths, and the interactive 3-D view in the browser (viser).

`_arm3d` (the arm's geometry and 3-D drawing), `_plot3d`, `_plot_time`, `_plot_retime` and the
public `plot` (`cobot_ik.plot`); `_view_scene` (what a redraw shows, in one compiled call),
`_view_meshes` (a robot file's meshes) and the public `view` (`cobot_ik.view`, the `view`
extra).
"""
