"""
Shell of the parametric studies: run the cases, write CSVs, plot, report.

:mod:`vbi_twin.core.parametric` defines the studies and runs one case; this package runs many
(:mod:`.runner`: serial, a local process pool or a Dask cluster), draws the paper's figures
(:mod:`.plots`) and writes ``REPORT.md`` (:mod:`.report`).
"""
