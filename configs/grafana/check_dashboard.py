#!/usr/bin/env python3
"""Print every distinct rotortwin metric referenced by the dashboard's panel queries.

Usage: python3 configs/grafana/check_dashboard.py [DASHBOARD.json]
(default: rotortwin.json beside this script). One name per line, sorted.
"""
import json
import pathlib
import re
import sys

METRIC = re.compile(r"rotortwin_[a-z0-9_]+")


def panels(items):
    """Every panel, including those nested in (collapsed) rows."""
    for panel in items:
        yield panel
        yield from panels(panel.get("panels", []))


def main() -> int:
    path = pathlib.Path(sys.argv[1]) if len(sys.argv) > 1 else pathlib.Path(__file__).with_name("rotortwin.json")
    dashboard = json.loads(path.read_text())
    names = set()
    for panel in panels(dashboard.get("panels", [])):
        for target in panel.get("targets", []):
            names.update(METRIC.findall(target.get("expr", "")))
    for name in sorted(names):
        print(name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
