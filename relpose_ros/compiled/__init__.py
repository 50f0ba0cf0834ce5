"""Compiled inner loops of the fast certifiable path and of the robust path (numba, nopython).

Every kernel is compiled with nogil=True (the node's worker thread can solve while the executor
runs) and cache=True: the machine code is written next to the sources (or, when the package is
installed read-only, to numba's per-user cache directory, or NUMBA_CACHE_DIR), so only the very
first call on a machine pays the compilation; later processes load it (docs/bench_fast.md,
"compiled path", gives both latencies). Nothing is downloaded at run time.

The Python wrappers that the rest of the package calls keep their names and signatures
(problem.essential_data_matrix, local.lm.refine_lm_essential, certificate.essential16.dual,
degeneracy.pure_rotation.parallax_test, degeneracy.planar.planar_test; robust.five_point.five_point_batch,
robust.consensus.msac_scores, geometry.residuals.sampson_angular, local.sampson's residuals, loss and
refine); the former pure-numpy versions live on only as the test oracles (test/fast_path_oracle.py,
test/robust_oracle.py). fast_solve runs the whole
first start of the fast path in one call (certificate.essential16.pipeline.solve_fast_fused);
pairs holds the per-pair terms that it and the single-purpose kernels share.
"""
