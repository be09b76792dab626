"""``bruce bench <area>``: timing benchmarks printing one JSON object (format in DESIGN.md, "Benchmarks")."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

from bruce.cli.common import print_json


def _areas() -> list[str]:
    import bruce.bench

    return sorted(m.name for m in pkgutil.iter_modules(bruce.bench.__path__) if m.name not in ("harness",)
                  and not m.name.startswith("_"))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="timing benchmarks (JSON: p50/p99 per case)",
                       description="Timing benchmarks. Each area prints one JSON object with a key per case "
                       "({p50_us, p99_us, n}) and a 'machine' key. Never run by the test suite.")
    p.set_defaults(_parser=p)
    areas = p.add_subparsers(dest="area", metavar="<area>", parser_class=type(p))
    for name in _areas():
        mod = importlib.import_module(f"bruce.bench.{name}")
        ap = areas.add_parser(name, help=(mod.__doc__ or "").strip().splitlines()[0] if mod.__doc__ else name,
                              description=mod.__doc__)
        ap.add_argument("--json", action="store_true", help="print JSON (the only output format; accepted for "
                        "uniformity)")
        if hasattr(mod, "add_arguments"):
            mod.add_arguments(ap)
        ap.set_defaults(func=lambda a, mod=mod: _run(mod, a))


def _run(mod, args) -> int:
    from bruce.bench.harness import machine_info

    res = mod.run(args)
    res["machine"] = machine_info()
    print_json(res)
    return 0
