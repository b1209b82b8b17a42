"""zdpin's benchmark package: a harness, shared cases, one module per item, child scripts.

``benchmarks/run.py`` is the command; :mod:`zdpin_bench.items` lists the items. A new item is one
module in ``items/`` with ``NUMBER``, ``TITLE``, ``available()`` and ``run(bench, quick)`` (see
:mod:`zdpin_bench.items`).
"""
