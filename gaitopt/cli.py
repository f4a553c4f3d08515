"""Command line: ``gaitopt <command> ...``; a thin layer over the public functions.

Exit codes: 0 success; 1 the work ran but failed (e.g. a gait could not be found); 2 bad input
(a configuration file or argument that cannot be used; the message names file, key and value).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from gaitopt.errors import ConfigError, GaitoptError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors are bad input too: exit 2
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


# ------------------------------------------------------------------------------------- model
def _parse_q(model, text: str | None) -> np.ndarray:
    """``--q`` as n_q comma-separated numbers, or ``name=value`` pairs (others zero); SI units."""
    q = np.zeros(model.n_q)
    if not text:
        return q
    items = [t.strip() for t in text.split(",") if t.strip()]
    if all("=" in t for t in items):
        for t in items:
            name, val = t.split("=", 1)
            name = name.strip()
            if name not in model.coordinates:
                raise ConfigError.single("--q", name, "unknown coordinate",
                                         allowed=", ".join(model.coordinates))
            q[model.coordinates.index(name)] = _float("--q", name, val)
        return q
    if len(items) != model.n_q:
        raise ConfigError.single("--q", "", f"expected {model.n_q} values or name=value pairs",
                                 value=text, allowed="q = (" + ", ".join(model.coordinates) + ")")
    return np.array([_float("--q", f"[{i}]", v) for i, v in enumerate(items)])


def _float(where, key, text) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError.single(where, key, "not a number", value=text, allowed="a number") \
            from None


def cmd_model_show(args) -> int:
    from gaitopt.model import load_model
    from gaitopt.model.report import model_report

    model = load_model(args.model)
    print(model_report(model))
    return EXIT_OK


def cmd_model_plot(args) -> int:
    from gaitopt.model import load_model
    from gaitopt.viz.model_plot import plot_model

    model = load_model(args.model)
    q = _parse_q(model, args.q)
    plot_model(model, q, args.output)
    print(f"wrote {args.output}")
    return EXIT_OK


# -------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="gaitopt", description="HZD gaits for bipeds and human-exoskeleton systems")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    model = sub.add_parser("model", help="inspect a model file")
    msub = model.add_subparsers(dest="action", required=True, parser_class=_Parser)
    show = msub.add_parser("show", help="degrees of freedom, inputs, masses, contacts, domains")
    show.add_argument("model", type=Path)
    show.set_defaults(func=cmd_model_show)
    plot = msub.add_parser("plot", help="draw the model at a configuration")
    plot.add_argument("model", type=Path)
    plot.add_argument("--q", help="configuration: n_q comma-separated values, or name=value "
                      "pairs (others 0); metres and radians")
    plot.add_argument("-o", "--output", type=Path, default=Path("model.png"))
    plot.set_defaults(func=cmd_model_plot)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except GaitoptError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
