"""Campaigns: many independent simulation runs (Monte-Carlo robustness, grids, design sweeps) on Dask distributed.

A campaign file (TOML) fixes the ``bruce sim`` options and the sampled inputs; each run is the inline runner (one
process, deterministic) on a Dask worker; the results table holds one row per run. Layering: above ``bruce.threads``
(it calls the inline runner), below ``bruce.cli``. ``dask.distributed`` and ``pyarrow`` come from the optional
``[campaign]`` extra and are imported only by :mod:`bruce.campaign.engine` and :mod:`bruce.campaign.results`.
"""
