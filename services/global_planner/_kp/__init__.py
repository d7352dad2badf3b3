"""Numba kernels of the key-point A* (``improved.py``), one module per concern.

Node ids: lattice point ``(X, Y)`` -> ``Y * (W + 1) + X`` ("corners"), cell ``(i, j)`` ->
``j * W + i`` ("cells", "paper"); ``roles`` is the 2-D role array of ``keypoints.py``.

* ``common``: the geometry every kernel shares (quadrants, pseudo-angles, tangency).
* ``shadows``: the sorted set of shadowed pseudo-angle intervals a scan keeps, ring geometry.
* ``scan``: the visibility scan from one point (``scan_visible``) and the query points' links.
* ``build``: the graph build (edge lists sorted by direction in one pool).
* ``landmarks``: graph distances from landmark nodes, for a sharper heuristic.
* ``search``: A* over the graph.
* ``path``: the search's node list as a path (cell-centre refinement, collinear points).
* ``update``: the incremental map update (which nodes see a change, their edges again).

Every kernel is compiled with ``cache=True``: a process loads it from numba's cache. numba
checks only the source file of the kernel it loads, not those of the kernels it calls, which
are compiled into it: after editing one module, delete the cache (``__pycache__/*.nb*``) so
that kernels in the other modules that call into it are compiled again.
"""
