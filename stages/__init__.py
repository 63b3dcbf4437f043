"""One thin entry per DVC stage: ``python -m stages.<name>`` (see stages/README.md).

Importing this package pins OpenBLAS's kernel and its one thread before any stage loads
numpy (:mod:`pipeline.infra.blas`), so the stages' outputs are the same bytes on every
x86-64 machine with AVX2, and parallel workers do not fight over BLAS threads.
"""

from pipeline.infra.blas import pin_blas

pin_blas()
