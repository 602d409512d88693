"""
Parameter studies of the closed loop on Ray: `biped_study SPEC.yaml -o DIR`.

:mod:`.spec` (SPEC.yaml validated and expanded into trials, pure), :mod:`.trials` (one trial
to one row, on the in-process loop or the ROS pipeline), :mod:`.engine` (Ray: batches,
retries, rows as they finish), :mod:`.results` (results.csv and Parquet), :mod:`.figures` and
:mod:`.summary` (maps, stability boundary, PD against PID, study.md); :mod:`.discussion`
(the paper's discussion measured: the gain against the excitation, mismatch, disturbance)
and :mod:`.gain_rule` (the natural frequency the paper's rule gives). Nothing is imported
here, so that `biped_study --help` loads neither Ray nor MuJoCo.
"""
