"""`jaxhex modal`: the measured modes of a record (ERA on its free decay), a table on
stdout, optionally a JSON file and the stabilization diagram."""

from __future__ import annotations

import sys

from .._base import _validation as check
from .._data._io import check_outputs
from ._commands import _check_figure, _check_out, _record_inputs, _record_path


def modal_command(args) -> int:
    import jaxhex

    from .._data._plot_modal import plot_stabilization

    record_path = _record_path(args.record)
    check_outputs({"--out": args.out, "--plot": args.plot}, _record_inputs([record_path]))
    _check_out(args.out, "JSON", ".json")
    _check_figure(args.plot)
    check.integer(args.max_order, "--max-order", 2, 400, "an even model order such as 80")
    if args.start is not None:
        check.real(args.start, "--start", fix="a time in seconds, e.g. 0.003")
    record = jaxhex.load_record(record_path)
    print(f"jaxhex modal: {record_path}: modal identification…", file=sys.stderr)
    orders = range(2, args.max_order + 1, 2)
    modes = jaxhex.modal_identify(record, orders=orders, start=args.start, method=args.method)
    print(
        f"  {modes.method}: {modes.n_samples} samples from t = {modes.t_start:.6g} s, "
        f"{len(modes.channels)} "
        f"channels, orders {modes.orders[0]}…{modes.orders[-1]}, {modes.block_rows} block "
        f"rows; Nyquist {modes.nyquist:.6g} Hz",
        file=sys.stderr,
    )
    print(modes.summary())
    if args.out:
        jaxhex.write_json(args.out, {"record": str(record_path), **modes.to_dict()})
        print(f"  wrote {args.out}", file=sys.stderr)
    if args.plot:
        plot_stabilization(modes, args.plot)
        print(f"  wrote {args.plot}", file=sys.stderr)
    return 0
