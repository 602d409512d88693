"""
The floating biped in MuJoCo: its plant, node, in-process loop, push recovery, bag and report.

:mod:`.plant` (the free-floating physics with ground contact and pushes), :mod:`.plant_node`
(the `mujoco_plant` node for ``base: floating``), :mod:`.loop` (plant and whole-body
controller in one process), :mod:`.push_recovery` (the largest push survived), :mod:`.bag`
(reading a recorded floating run back), :mod:`.report` and :mod:`.bag_report` (its figures
and tables), :mod:`.run_outputs` (the push bisection, videos and outcome line both reports
share).
"""
