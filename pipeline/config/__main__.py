"""Regenerate or check ``params.yaml``, or print a composed configuration.

python -m pipeline.config --write-params              # params.yaml from the default preset
python -m pipeline.config --check                     # exit 1 if params.yaml is stale
                                                      # (against the preset it records)
python -m pipeline.config --show preset=smoke         # print a composition
python -m pipeline.config --write-params --params /tmp/p.yaml preset=smoke
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import yaml

from pipeline.config.compose import PARAMS_FILE, params_text
from pipeline.config.errors import ConfigError
from pipeline.infra.atomic import write_text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.config", description=__doc__)
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write-params", action="store_true", help="write the params file")
    mode.add_argument("--check", action="store_true", help="fail if the params file is stale")
    mode.add_argument("--show", action="store_true", help="print the composed YAML")
    parser.add_argument("--params", type=Path, default=Path(PARAMS_FILE))
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. preset=smoke")
    args = parser.parse_args(argv)
    overrides = list(args.overrides)
    preset = None
    if args.check and not any(o.startswith("preset=") for o in overrides):
        preset = recorded_preset(args.params)  # check a smoke file against smoke
        overrides = [f"preset={preset}", *overrides] if preset else overrides
    try:
        text = params_text(overrides)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.show:
        print(text, end="")
    elif args.write_params:
        write_text(args.params, text)
        print(f"wrote {args.params}")
    else:
        current = args.params.read_text(encoding="utf-8") if args.params.is_file() else ""
        if current != text:
            against = f" against the {preset} preset" if preset else ""
            again = " ".join(["python -m pipeline.config --write-params", *overrides])
            print(f"{args.params} is stale{against}: run `{again}`")
            return 1
        print(f"{args.params} is up to date")
    return 0


def recorded_preset(path: Path) -> str | None:
    """The ``preset`` a params file records (None: no file, not YAML, or no preset)."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return None
    preset = data.get("preset") if isinstance(data, dict) else None
    return preset if isinstance(preset, str) else None


if __name__ == "__main__":
    raise SystemExit(main())
