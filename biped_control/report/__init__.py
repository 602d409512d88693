"""
Reports of recorded runs: the paper's figures and tables from a bag, free of rclpy.

:mod:`.build` puts a report together from its sections: the run read from a bag
(:mod:`.bag_analysis`), the parameters it used (:mod:`.run_info`, :mod:`.parameters`), the
static torques (:mod:`.static_torques`), the workspace (:mod:`.workspace_section`) and the
study, which the caller computes (it runs the simulator, which this package never imports).
:mod:`.figures` draws the figures, :mod:`.markdown` renders ``report.md`` and :mod:`.files`
writes every file atomically.
"""
