"""relpose_bench: reproduce the seed's experiments (§6, supp. §9) against baselines and peers.

    relpose_bench --out DIR [--instances K] [--methods sdp,fast,8pt,...] [--quick] [--bags BAG ...]

Modules: sweeps (synthetic settings and the run loop), methods (adapters with one output type),
metrics (per-instance gap / errors), plots (PNG figures), report (CSV and Markdown), cli.
"""
