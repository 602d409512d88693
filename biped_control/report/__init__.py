"""
Reports of recorded runs: the paper's figures and tables from a bag, free of rclpy.

:mod:`.bag_analysis` reads a bag into arrays, :mod:`.build` computes the numbers and writes
the files, :mod:`.figures` draws them and :mod:`.markdown` renders ``report.md``.
"""
