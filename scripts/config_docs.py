"""Write ``docs/configuration.md`` from the schemas: ``python scripts/config_docs.py [--check]``.

``--check`` writes nothing and exits 1 when the committed page differs from the schemas.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from quadrl.config import TrainConfig
from quadrl.config_docs import render, undocumented
from quadrl.evaluation.config import EvalAppConfig
from quadrl.export.config import ExportConfig

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "configuration.md"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the page is stale")
    args = parser.parse_args()
    missing = undocumented(TrainConfig) + undocumented(EvalAppConfig) + undocumented(ExportConfig)
    if missing:
        print(f"error: keys without a doc(help=...) in the schema: {missing}", file=sys.stderr)
        return 1
    text = render(ROOT / "conf")
    if args.check:
        if not PAGE.exists() or PAGE.read_text() != text:
            print(
                f"error: {PAGE.relative_to(ROOT)} is stale: run python scripts/config_docs.py",
                file=sys.stderr,
            )
            return 1
        return 0
    PAGE.write_text(text)
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
