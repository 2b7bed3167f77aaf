"""tmpc_studies: the studies around the tmpc controller library.

The paper's Section VI experiment and its figures (:mod:`tmpc_studies.paper`,
:mod:`tmpc_studies.plots`), animations of closed loops (:mod:`tmpc_studies.animate`), the
randomized campaign and the edges study
(:mod:`tmpc_studies.campaign`), the independent CasADi formulation of OCP (18) and the peer
bench (:mod:`tmpc_studies.peers`, :mod:`tmpc_studies.bench_peers`), the multistart check
(:mod:`tmpc_studies.multistart_check`), the Python-overhead bench (:mod:`tmpc_studies.bench`)
and their command line (``python -m tmpc_studies``, :mod:`tmpc_studies.cli`, with the shared
option style of :mod:`tmpc_studies.cliutil`). They use only the
public API of :mod:`tmpc`. Submodules are imported on use, so ``import tmpc_studies`` needs
neither matplotlib nor casadi.
"""

from __future__ import annotations

__all__: list[str] = []
