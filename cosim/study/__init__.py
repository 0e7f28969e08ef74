"""Studies for ``cosim sweep``: the study file and its cases (:mod:`.spec`), the table of
finished cases (:mod:`.table`), the summary and plots (:mod:`.report`), and what runs on a
Dask worker (:mod:`.worker`, :mod:`.runner`); the engine is :mod:`pendulum3d.cosim.sweep`.
"""
