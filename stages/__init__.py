"""One thin entry per DVC stage: ``python -m stages.<name>`` (see stages/README.md).

Importing this package pins OpenBLAS's kernel before any stage loads numpy
(:mod:`pipeline.infra.blas`), so the stages' outputs are the same bytes on every x86-64
machine with AVX2.
"""

from pipeline.infra.blas import pin_blas_kernel

pin_blas_kernel()
